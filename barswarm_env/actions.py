"""Action validation and conversion from the normalised body-frame action to world velocity.

Bar embodiment: an action is ``(forward, sideways, turn)`` in [-1, 1]^3: speed
along the bar (towards end B), speed across it, and turn rate, scaled by
``max_speed`` and ``max_turn_rate``. Unicycle embodiment: ``(q_A, w_A, q_B, w_B)``
in [-1, 1]^4, each robot's linear and angular speed scaled by ``robot_max_speed``
and ``robot_max_turn_rate``. Finite values outside [-1, 1] are clipped; NaN, inf, a
wrong shape, a non-numeric value, or a missing or unknown agent raise.
"""

from __future__ import annotations

import numpy as np

from .config import BarSwarmConfig

ACTION_SIZE = 3
#: Unicycle embodiment: (linear, angular) of robot A, then of robot B.
UNICYCLE_ACTION_SIZE = 4


def action_size(embodiment: str) -> int:
    return UNICYCLE_ACTION_SIZE if embodiment == "unicycle" else ACTION_SIZE


def stack_actions(actions, agents: list[str], size: int = ACTION_SIZE) -> np.ndarray:
    """Validate an actions dict for the live ``agents``; return (N, 3) float64, unclipped.

    Keys, types and shapes are checked here; finiteness and clipping are left to the
    backend's ``commands`` (which calls ``raise_not_finite`` on failure).
    """
    if not agents:
        raise ValueError("step() called after the episode ended (no live agents): call reset() first")
    if not isinstance(actions, dict):
        raise TypeError(f"actions must be a dict mapping agent name to action, got {type(actions).__name__}")
    if actions.keys() != set(agents):
        _check_keys(actions, agents)
    try:  # fast path: one conversion for all agents
        out = np.array([actions[a] for a in agents], dtype=float)
    except (TypeError, ValueError):
        out = None
    if out is None or out.shape != (len(agents), size):
        for agent in agents:  # slow path, only to name the offending agent
            _one_action(agent, actions[agent], size)
    return out


def action_array(actions, agents: list[str], size: int = ACTION_SIZE) -> np.ndarray:
    """Validate an (N, size) action array whose row k is live agent k's; return a float64 copy, unclipped.

    The array form of ``stack_actions`` (for ``step_array``); finiteness is left to the backend too.
    """
    if not agents:
        raise ValueError("step_array() called after the episode ended (no live agents): call reset() first")
    if isinstance(actions, dict):
        raise TypeError("step_array() takes an (N, action size) array; pass a dict to step() instead")
    try:
        out = np.array(actions, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"actions must be a numeric array of shape ({len(agents)}, {size}), got {type(actions).__name__}"
        ) from None
    if out.shape != (len(agents), size):
        raise ValueError(
            f"actions have shape {out.shape}: must be ({len(agents)}, {size}) = (live agents, action size)"
        )
    return out


def raise_not_finite(act: np.ndarray, agents: list[str]) -> None:
    """Raise the ValueError that names the first agent whose action is NaN or inf."""
    for agent, row in zip(agents, act):
        _one_action(agent, row, len(row))
    raise AssertionError("raise_not_finite called with finite actions")  # pragma: no cover


def _check_keys(actions: dict, agents: list[str]) -> None:
    unknown = [a for a in actions if a not in agents]
    if unknown:
        raise ValueError(f"actions given for unknown or finished agent(s) {unknown}; live agents are {agents}")
    missing = [a for a in agents if a not in actions]
    raise ValueError(f"actions missing for agent(s) {missing}: every live agent must act each step")


def _one_action(agent: str, action, size: int) -> np.ndarray:
    try:
        arr = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"action for {agent} must be numeric, shape ({size},), got {action!r}") from None
    if arr.shape != (size,):
        raise ValueError(f"action for {agent} has shape {arr.shape}: must be ({size},)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action for {agent} is not finite: {arr.tolist()} (NaN and inf are rejected)")
    return arr


def body_to_world(actions: np.ndarray, body_angle: np.ndarray, config: BarSwarmConfig) -> np.ndarray:
    """World-frame (vx, vy, omega), shape (N, 3), of normalised body-frame actions."""
    cos, sin = np.cos(body_angle), np.sin(body_angle)
    fwd, side = actions[:, 0] * config.max_speed, actions[:, 1] * config.max_speed
    return np.column_stack((cos * fwd - sin * side, sin * fwd + cos * side, actions[:, 2] * config.max_turn_rate))


def body_velocity_to_action(velocity: np.ndarray, config: BarSwarmConfig) -> np.ndarray:
    """Normalised actions (unclipped) of body-frame (v_forward, v_side, omega)."""
    scale = np.array((config.max_speed, config.max_speed, config.max_turn_rate))
    return np.asarray(velocity, dtype=float) / scale


def world_to_body(velocity: np.ndarray, body_angle: np.ndarray, config: BarSwarmConfig) -> np.ndarray:
    """Normalised body-frame actions (unclipped) of world-frame (vx, vy, omega)."""
    cos, sin = np.cos(body_angle), np.sin(body_angle)
    vx, vy = velocity[..., 0], velocity[..., 1]
    body = np.stack((cos * vx + sin * vy, cos * vy - sin * vx, velocity[..., 2]), axis=-1)
    return body_velocity_to_action(body, config)


def drive_commands(act: np.ndarray, config: BarSwarmConfig, drive: np.ndarray) -> bool:
    """Unicycle: clipped (N, 4) actions into the robots' (2N, 2) (q m/s, w rad/s); False if not finite."""
    if not np.isfinite(act).all():
        return False
    scale = np.array((config.robot_max_speed, config.robot_max_turn_rate))
    drive[:] = np.clip(act, -1.0, 1.0).reshape(-1, 2) * scale
    return True
