"""Action validation, and the bar frame's conversions between normalised actions and velocities.

What an action means is its embodiment's (``barswarm_env.embodiments``): an (N, 3)
``(forward, sideways, turn)`` array for bars, an (N, 4) ``(q_A, w_A, q_B, w_B)`` array
for unicycles. Validation here takes the size as an argument. ``body_to_world``,
``world_to_body`` and ``body_velocity_to_action`` convert the bar embodiment's action
(speed along the bar towards end B, speed across it, turn rate; scaled by
``max_speed`` and ``max_turn_rate``), which the expert's bar-level law also speaks.

Accepted: arrays (or nested lists) of real numbers, that is numpy dtype kinds
integer, unsigned integer and floating (``REAL_KINDS``). Refused with ``TypeError``:
bool, complex, string, bytes, datetime64, timedelta64, object and masked arrays.
Finite values outside [-1, 1] are clipped, with one ``ActionOutOfBoundsWarning``
per episode (``warn_out_of_bounds``); NaN, inf, a wrong shape, or a missing or
unknown agent raise ``ValueError``.
"""

from __future__ import annotations

import operator
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: config imports the modules that import this one
    from .config import BarSwarmConfig


#: numpy dtype kinds accepted as actions: signed int, unsigned int, floating (not bool "b" or complex "c").
REAL_KINDS = "iuf"
_ALLOWED = "an array of real numbers (integer or floating dtype)"
_REFUSED = "bool, complex, string, datetime, object and masked arrays are refused"
#: Bounds of every action component (the action space is Box(-1, 1)).
ACTION_LOW, ACTION_HIGH = -1.0, 1.0
_NDARRAY = np.ndarray  # the per-action type test reads a module global, not numpy's attribute


class ActionOutOfBoundsWarning(UserWarning):
    """An action outside [-1, 1] was clipped (issued at most once per episode)."""


def agent_lookup(agents: list[str]) -> Callable[[dict], tuple]:
    """A function of an actions dict returning the values of ``agents``, in order, as a tuple (``KeyError`` if
    one is missing): ``operator.itemgetter``'s one C call instead of a lookup per agent in Python. For
    ``stack_actions``' ``lookup``; made once per list of agents (an env's ``possible_agents``)."""
    if len(agents) == 1:  # itemgetter of one key returns the value itself, not a tuple
        (agent,) = agents
        return lambda actions: (actions[agent],)
    return operator.itemgetter(*agents)


def stack_actions(actions, agents: list[str], size: int, lookup: Callable[[dict], tuple] | None = None) -> np.ndarray:
    """Validate an actions dict for the live ``agents``; return (N, size) float64, unclipped.

    Keys, types and shapes are checked here; finiteness and clipping are left to the
    backend's ``commands`` (which calls ``raise_not_finite`` on failure). ``lookup``: ``agent_lookup(agents)``
    if the caller keeps one (the values it returns must be those of exactly ``agents``, in order).
    """
    if type(actions) is dict and len(actions) == len(agents) and agents:  # the usual dict: one lookup per agent
        try:
            values = [actions[a] for a in agents] if lookup is None else lookup(actions)
        except KeyError:
            values = None
        rows = None if values is None else _joined_rows(values, size)
        if rows is not None:
            return rows
    return _stack_checked(actions, agents, size)


def _joined_rows(values: list | tuple, size: int) -> np.ndarray | None:
    """The values as one new float64 (len(values), size) array if every one is a plain, C-contiguous
    ``np.ndarray`` (never masked) of shape (size,) and of the first one's real dtype, else None.

    One join of their buffers, read as that dtype in that shape (``np.ndarray`` on the bytes: one call
    where ``frombuffer`` and ``reshape`` are two), then one conversion: the bytes ``np.asarray`` would
    stack, read as the same dtype, so the floats are the same; anything else (another type, shape or
    dtype, a strided row) is left to the checked path, which raises or stacks it.
    """
    first = values[0]
    if type(first) is not _NDARRAY or first.dtype.kind not in REAL_KINDS:
        return None
    dtype = first.dtype
    for value in values:  # shape (size,) read as ndim and len: no shape tuple built per value
        if type(value) is not _NDARRAY or value.dtype is not dtype or value.ndim != 1 or len(value) != size:
            return None
    try:
        data = b"".join(values)
    except TypeError:  # a row that is not C-contiguous exports no simple buffer
        return None
    return _NDARRAY((len(values), size), dtype, data).astype(float)  # exactly the bytes: every row is (size,)


def _stack_checked(actions, agents: list[str], size: int) -> np.ndarray:
    """``stack_actions`` for any input: raises the error naming the offending key or agent, else stacks."""
    if not agents:
        raise ValueError("step() called after the episode ended (no live agents): call reset() first")
    if not isinstance(actions, dict):
        raise TypeError(f"actions must be a dict mapping agent name to action, got {type(actions).__name__}")
    if type(actions) is dict and len(actions) == len(agents):  # every agent found: no other key (no set built)
        try:
            values = [actions[a] for a in agents]
        except KeyError:
            _check_keys(actions, agents)
    else:  # a dict subclass may answer a missing key (defaultdict): compare the keys first
        if actions.keys() != set(agents):
            _check_keys(actions, agents)
        values = [actions[a] for a in agents]
    try:  # fast path: one conversion for all agents, dtype as given so that it can be checked
        raw = np.asarray(values)
    except (TypeError, ValueError):
        raw = None
    if (
        raw is None
        or raw.dtype.kind not in REAL_KINDS
        or raw.shape != (len(agents), size)
        or not _all_real(values)  # stacking promotes bool to float and drops masks: check each
    ):
        # slow path: name the offending agent (raises); rows that all pass are stacked
        return np.array([check_action(agent, v, size, finite=False) for agent, v in zip(agents, values)])
    return raw.astype(float)


def action_array(actions, agents: list[str], size: int) -> np.ndarray:
    """Validate an (N, size) action array whose row k is live agent k's; return a float64 copy, unclipped.

    The array form of ``stack_actions`` (for ``step_array``); finiteness is left to the backend too.
    """
    if (  # the usual input, a plain (never masked) array of a real dtype and the right shape: one copy
        type(actions) is _NDARRAY
        and actions.dtype.kind in REAL_KINDS
        and actions.ndim == 2
        and len(actions) == len(agents)
        and actions.shape[1] == size
        and agents
    ):
        return actions.astype(float)
    if not agents:
        raise ValueError("step_array() called after the episode ended (no live agents): call reset() first")
    if isinstance(actions, dict):
        raise TypeError("step_array() takes an (N, action size) array; pass a dict to step() instead")
    try:
        raw = np.asarray(actions)
    except (TypeError, ValueError):
        raw = None
    if isinstance(actions, np.ma.MaskedArray):
        raise TypeError(f"{_expected(agents, size)}, not a masked array: pass actions.filled(value) instead")
    rows_differ = isinstance(actions, (list, tuple)) and not all(map(_is_real, actions))  # bool rows promote
    if raw is None or raw.dtype.kind not in REAL_KINDS or rows_differ:
        expected = _expected(agents, size)
        if isinstance(actions, (list, tuple, np.ndarray)) and len(actions) == len(agents):
            for agent, row in zip(agents, actions):  # name the first offending agent (row k is bar_k's)
                try:
                    check_action(agent, row, size, finite=False)
                except TypeError as exc:
                    raise TypeError(f"{expected}: {exc}") from None
        raise TypeError(
            f"{expected} of real numbers (integer or floating dtype), got {type(actions).__name__} "
            f"of dtype {getattr(raw, 'dtype', None)}; {_REFUSED}"
        )
    if raw.shape != (len(agents), size):
        raise ValueError(
            f"actions have shape {raw.shape}: must be ({len(agents)}, {size}) = (live agents, action size)"
        )
    return raw.astype(float)  # a copy: the episode record must not alias the caller's buffer


def _expected(agents: list[str], size: int) -> str:
    """The start of ``action_array``'s type errors (built only when one is raised)."""
    return f"actions must be a numeric array of shape ({len(agents)}, {size})"


def warn_out_of_bounds(act: np.ndarray, agents: list[str]) -> bool:
    """Issue one ``ActionOutOfBoundsWarning`` if a finite action is outside [-1, 1]; return whether it did.

    Actions that are not all finite are left to the step's ``ValueError`` (no warning).
    The caller keeps the flag, so the warning is given at most once per episode; its text
    names the agent only, so Python's default filter shows it once per call site and agent.
    """
    if not clipped(act, ACTION_LOW, ACTION_HIGH):
        return False
    k = int(np.argmax(((act < ACTION_LOW) | (act > ACTION_HIGH)).any(axis=1)))
    # No values in the text: Python's default filter then shows it once per call site and agent, not per episode.
    warnings.warn(
        f"an action of {agents[k]} was outside the action space [{ACTION_LOW}, {ACTION_HIGH}] and was clipped: "
        "barswarm clips out-of-range actions and warns at most once per episode "
        "(filter barswarm_env.ActionOutOfBoundsWarning to silence it)",
        ActionOutOfBoundsWarning,
        stacklevel=3,
    )
    return True


def clipped(act: np.ndarray, low: float, high: float) -> bool:
    """True if every action is finite and one is outside [low, high] (what ``warn_out_of_bounds`` warns about).

    The numpy reference of ``kernels.clipped``, which the numba backend's step calls instead.
    """
    outside = (act < low) | (act > high)  # NaN compares False
    return bool(outside.any() and np.isfinite(act).all())


def raise_not_finite(act: np.ndarray, agents: list[str]) -> None:
    """Raise the ValueError that names the first agent whose action is NaN or inf."""
    for agent, row in zip(agents, act):
        check_action(agent, row, len(row))
    raise AssertionError("raise_not_finite called with finite actions")  # pragma: no cover


def _check_keys(actions: dict, agents: list[str]) -> None:
    unknown = [a for a in actions if a not in agents]
    if unknown:
        raise ValueError(f"actions given for unknown or finished agent(s) {unknown}; live agents are {agents}")
    missing = [a for a in agents if a not in actions]
    raise ValueError(f"actions missing for agent(s) {missing}: every live agent must act each step")


def _all_real(values) -> bool:
    """True if every value passes ``_is_real``; plain arrays (the usual case) are checked inline."""
    for value in values:
        if type(value) is not _NDARRAY or value.dtype.kind not in REAL_KINDS:
            return all(map(_is_real, values))
    return True


def _is_real(value) -> bool:
    """True if ``value`` is not masked and has (or numpy infers for it) a real-number dtype."""
    if type(value) is np.ndarray:  # the usual case, checked first: a plain array is never masked
        return value.dtype.kind in REAL_KINDS
    dtype = getattr(value, "dtype", None)
    if not isinstance(dtype, np.dtype):  # lists, scalars, tensors of other libraries
        try:
            dtype = np.asarray(value).dtype
        except (TypeError, ValueError):
            return False
    return dtype.kind in REAL_KINDS and not isinstance(value, np.ma.MaskedArray)


def check_action(agent: str, action, size: int, finite: bool = True) -> np.ndarray:
    """Validate one agent's action (dtype, shape and, if ``finite``, finiteness); return it as float64."""
    expected = f"action for {agent} must be numeric, {_ALLOWED} of shape ({size},)"
    if isinstance(action, np.ma.MaskedArray):
        raise TypeError(f"{expected}, not a masked array: pass action.filled(value) instead")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):
        raise TypeError(f"{expected}, got {action!r}") from None
    if raw.dtype.kind not in REAL_KINDS:
        raise TypeError(f"{expected}, not dtype {raw.dtype} ({_REFUSED}); got {action!r}")
    if raw.shape != (size,):
        raise ValueError(f"action for {agent} has shape {raw.shape}: must be ({size},)")
    arr = raw.astype(float)
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"action for {agent} is not finite: {arr.tolist()} (NaN and inf are rejected)")
    return arr


def body_to_world(actions: np.ndarray, body_angle: np.ndarray, config: BarSwarmConfig, out=None) -> np.ndarray:
    """World-frame (vx, vy, omega), shape (N, 3), of normalised body-frame actions (written into ``out`` if given)."""
    cos, sin = np.cos(body_angle), np.sin(body_angle)
    fwd, side = actions[:, 0] * config.max_speed, actions[:, 1] * config.max_speed
    if out is None:
        out = np.empty((len(actions), 3))
    out[:, 0], out[:, 1] = cos * fwd - sin * side, sin * fwd + cos * side
    np.multiply(actions[:, 2], config.max_turn_rate, out=out[:, 2])
    return out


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
