"""How each embodiment's action becomes the bar twist the filter works on, and back.

The filter's variable is the bar's normalised body-frame twist a = v / scale (v = (v_forward,
v_side, omega)), per bar, in the box [-1, 1]^3. ``body_for(config, layout)`` gives

* ``BarBody``: the bar's action is that twist (scale ``max_speed``, ``max_speed``,
  ``max_turn_rate``); the actuator reaches it at ``max_force`` / ``bar_mass`` and
  ``max_torque`` / the bar's moment of inertia;
* ``UnicycleBody``: the two robots' (q, w) move their control points (``baselines.unicycle.
  control_point_velocity``, headings from the observation), which carry the bar's ends: the
  twist is the rigid motion of the two points (mean velocity; turn rate from their difference
  across the bar over 2 h). The box is what the robots can give: a control point moves at up to
  s = hypot(robot_max_speed, control_offset * robot_max_turn_rate), so the scale is (s, s, s / h).
  A changed twist goes back to robot commands through the embodiment's own conversion, the
  expert adapter (``baselines.unicycle.unicycle_actions``: endpoint tracking, held I/O
  linearisation); the robots' actuators push the bar with 2 ``robot_max_force`` over the
  carried mass. An unchanged twist keeps the proposed robot commands as they were.
"""

from __future__ import annotations

import numpy as np
import pymunk

from .barrier import Actuator


class BarBody:
    """The bar embodiment: the action is the normalised twist."""

    #: The action is the twist itself (a loss on the filter's conditions can read the policy's action as x).
    action_is_twist = True

    def __init__(self, cfg, layout):
        h = cfg.half_lengths
        self.scale = np.tile((cfg.max_speed, cfg.max_speed, cfg.max_turn_rate), (cfg.n_bars, 1))
        moment = np.array([pymunk.moment_for_segment(cfg.bar_mass, (-x, 0), (x, 0), cfg.bar_radius) for x in h])
        self.actuator = Actuator(np.full(len(h), cfg.max_force / cfg.bar_mass), cfg.max_torque / moment, cfg.dt)

    def to_twist(self, actions, obs):
        return np.minimum(np.maximum(actions, -1.0), 1.0)  # np.clip, without its overhead

    def from_twist(self, twist, obs, actions, changed):
        return twist


class UnicycleBody:
    """Two robots per bar: their commands <-> the carried bar's twist."""

    #: The robots' commands map to the twist non-linearly.
    action_is_twist = False

    def __init__(self, cfg, layout):
        from baselines.swarm_law import ExpertSettings

        self.config, self.layout, self.settings = cfg, layout, ExpertSettings()
        h = cfg.half_lengths
        reach = float(np.hypot(cfg.robot_max_speed, cfg.control_offset * cfg.robot_max_turn_rate))
        self.scale = np.column_stack((np.full(len(h), reach), np.full(len(h), reach), reach / h))
        carried = cfg.bar_mass + 2.0 * cfg.robot_mass
        bar_moment = np.array([pymunk.moment_for_segment(cfg.bar_mass, (-x, 0), (x, 0), cfg.bar_radius) for x in h])
        moment = bar_moment + 2.0 * cfg.robot_mass * h * h
        force = 2.0 * cfg.robot_max_force
        self.actuator = Actuator(np.full(len(h), force / carried), force * h / moment, cfg.dt)

    def headings(self, obs):
        sc = obs[:, self.layout.robot_heading].reshape(-1, 2, 2)
        return np.arctan2(sc[..., 0], sc[..., 1])  # (N, 2) robot A, B relative to the bar

    def to_twist(self, actions, obs):
        from baselines.unicycle import control_point_velocity

        cfg = self.config
        act = np.clip(actions, -1.0, 1.0).reshape(-1, 2, 2)
        q, w = act[..., 0] * cfg.robot_max_speed, act[..., 1] * cfg.robot_max_turn_rate
        v = control_point_velocity(q, w, self.headings(obs), cfg.control_offset)  # (N, 2, 2) bar frame
        h = obs[:, self.layout.own_half_length][:, 0]
        twist = np.column_stack((v.mean(axis=1), (v[:, 1, 1] - v[:, 0, 1]) / (2.0 * h)))
        return twist / self.scale

    def from_twist(self, twist, obs, actions, changed):
        from baselines.unicycle import unicycle_actions

        out = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        rows = np.flatnonzero(changed)
        if len(rows):
            s = self.settings
            velocity = twist[rows] * self.scale[rows]
            out[rows] = unicycle_actions(
                velocity, obs[rows], self.layout, self.config,
                s.endpoint_feedforward, s.endpoint_gain, s.endpoint_speed_share,
            )  # fmt: skip
        return out


BODIES = {"bar": BarBody, "unicycle": UnicycleBody}


def action_is_twist(embodiment: str) -> bool:
    """Whether the filter's body for ``embodiment`` takes the normalised twist itself as its action."""
    body = BODIES.get(embodiment)
    return body is not None and body.action_is_twist


def body_for(cfg, layout):
    """The filter's view of ``cfg.embodiment``; ValueError for a body it does not know."""
    if cfg.embodiment not in BODIES:
        raise ValueError(
            f"embodiment={cfg.embodiment!r} is invalid for SafetyFilter: it filters {sorted(BODIES)} "
            "(a body whose action maps to and from the bar's twist)"
        )
    return BODIES[cfg.embodiment](cfg, layout)
