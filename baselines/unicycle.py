"""Expert for the two-unicycle embodiment (paper section V-A): endpoint tracking + I/O linearisation.

From the bar-level law (``swarm_law``; body-frame bar velocity v, omega):

1. desired endpoint velocities (eq. 29): p_dot_des^X = k1 p_dot^X + k2 (p_des^X - p^X),
   where p_dot^X = v -+ h omega u_perp is eq. 7 differentiated (A: -, B: +) and
   p_des^X - p^X is minus the robot's tracking offset, which the observation carries;
2. each robot's (q, w) by input/output linearisation of its control point, g ahead
   of the axle on heading phi (docs/paper-departures.md, point 4, corrects eq. 31):
       q = cos(phi) x_dot + sin(phi) y_dot,   w = (-sin(phi) x_dot + cos(phi) y_dot) / g
   which is defined for every heading (the printed matrix divides by sin and cos),
   evaluated at the heading midway through the held control period (``held_io_linearisation``);
   with the feed-forward part first capped, per bar, to ``speed_share`` of robot_max_speed
   at its faster end, so that the endpoint-error feedback keeps the rest of the robots'
   speed even while the law asks for more than they can give (without the cap, a fast
   turn saturates both robots, the feedback is scaled down with the rest, and the
   robots' spacing stretches beyond the coupling's play);
3. a bar whose robots' commands exceed robot_max_speed or robot_max_turn_rate has
   both robots scaled down by the same factor, which keeps the bar's motion direction.

All vectors are in the bar's frame: q and w are invariant under that common rotation.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.snapshot import backend_name

from .adapters import ExpertAdapter
from .unicycle_kernel import robot_actions

#: Fixed-point iterations of the held I/O linearisation (``held_io_linearisation``).
HELD_ITERATIONS = 3


def io_linearisation(p_dot_des, heading, offset: float):
    """(q, w) making a unicycle's control point (``offset`` ahead of its axle) move at ``p_dot_des``."""
    p_dot_des = np.asarray(p_dot_des, dtype=float)
    cos, sin = np.cos(heading), np.sin(heading)
    q = cos * p_dot_des[..., 0] + sin * p_dot_des[..., 1]
    w = (-sin * p_dot_des[..., 0] + cos * p_dot_des[..., 1]) / offset
    return q, w


def held_io_linearisation(p_dot_des, heading, offset: float, dt: float, iterations: int = HELD_ITERATIONS):
    """(q, w) which, held for ``dt``, move the control point by ``p_dot_des * dt`` on average.

    The env holds each command for a control period, during which the heading turns
    by w dt and the plain law's control-point velocity turns with it. Held (q, w)
    move the control point on average along heading + w dt / 2 with speed scaled by
    sinc(w dt / 2), so the law is evaluated at that midpoint heading and divided by
    the sinc (a fixed point in w, found in a few iterations).
    """
    q, w = io_linearisation(p_dot_des, heading, offset)
    for _ in range(iterations):
        half = 0.5 * w * dt
        q, w = io_linearisation(p_dot_des, heading + half, offset)
        shrink = np.sinc(half / np.pi)  # numpy's sinc is sin(pi x) / (pi x)
        q, w = q / shrink, w / shrink
    return q, w


def control_point_velocity(q, w, heading, offset: float):
    """Forward kinematics: velocity of the control point of a unicycle driven with (q, w)."""
    cos, sin = np.cos(heading), np.sin(heading)
    return np.stack((q * cos - offset * w * sin, q * sin + offset * w * cos), axis=-1)


def endpoint_velocities(bar_velocity, half_length):
    """(..., 2, 2) velocities of ends A and B in the bar frame for body-frame bar velocity (..., 3)."""
    v = bar_velocity[..., None, :2]
    spin = np.asarray(half_length)[..., None] * bar_velocity[..., 2:3]  # h omega, along u_perp = (0, 1)
    signs = np.array([-1.0, 1.0])
    out = np.broadcast_to(v, v.shape[:-2] + (2, 2)).copy()
    out[..., 1] += signs * spin
    return out


def capped_feedforward(endpoint_velocity, max_speed: float):
    """Endpoint velocities (N, 2, 2) scaled per bar so that the faster end moves at most ``max_speed``."""
    peak = np.linalg.norm(endpoint_velocity, axis=-1).max(axis=1)
    return endpoint_velocity / np.maximum(1.0, peak / max_speed)[:, None, None]


def unicycle_actions(bar_velocity, obs, layout, config, k1: float, k2: float, speed_share: float) -> np.ndarray:
    """Normalised (N, 4) robot actions (q_A, w_A, q_B, w_B) that carry out body-frame ``bar_velocity``:
    in one compiled call (``baselines.unicycle_kernel``) on the numba backend, else ``unicycle_actions_numpy``."""
    if backend_name() != "numba":
        return unicycle_actions_numpy(bar_velocity, obs, layout, config, k1, k2, speed_share)
    n = len(obs)
    params = (
        k1, k2, speed_share * config.robot_max_speed, config.control_offset, config.dt, config.robot_max_speed,
        config.robot_max_turn_rate,
    )  # fmt: skip
    out = np.empty((n, 4))
    robot_actions(
        np.ascontiguousarray(bar_velocity, dtype=float),
        np.ascontiguousarray(obs[:, layout.own_half_length][:, 0], dtype=float),
        np.ascontiguousarray(obs[:, layout.robot_offset], dtype=float).reshape(n, 2, 2),
        np.ascontiguousarray(obs[:, layout.robot_heading], dtype=float).reshape(n, 2, 2),
        np.array(params, dtype=float), HELD_ITERATIONS, out,
    )  # fmt: skip
    return out


def unicycle_actions_numpy(bar_velocity, obs, layout, config, k1: float, k2: float, speed_share: float):
    """``unicycle_actions`` in vectorised numpy (the reference the compiled one is checked against)."""
    h = obs[:, layout.own_half_length][:, 0].astype(float)
    offset = obs[:, layout.robot_offset].astype(float).reshape(-1, 2, 2)
    heading_sc = obs[:, layout.robot_heading].astype(float).reshape(-1, 2, 2)
    heading = np.arctan2(heading_sc[..., 0], heading_sc[..., 1])
    feedforward = capped_feedforward(k1 * endpoint_velocities(bar_velocity, h), speed_share * config.robot_max_speed)
    p_dot_des = feedforward - k2 * offset
    q, w = held_io_linearisation(p_dot_des, heading, config.control_offset, config.dt)
    q, w = q / config.robot_max_speed, w / config.robot_max_turn_rate
    excess = np.maximum(np.abs(q).max(axis=1), np.abs(w).max(axis=1))
    scale = 1.0 / np.maximum(1.0, excess)[:, None]
    return np.stack((q * scale, w * scale), axis=-1).reshape(-1, 4)


class UnicycleExpert(ExpertAdapter):
    """Unicycles (the adapter of ``embodiment="unicycle"``, ``baselines.adapter_registry``): the law
    slowed and planned over the robots' lag (``ExpertSettings.unicycle_law_gain``, ``unicycle_guard_lag``),
    carried out by ``unicycle_actions`` with the endpoint gains k1, k2 and the feed-forward's speed share."""

    def law_gain(self, settings) -> float:
        return settings.unicycle_law_gain

    def guard_lag(self, settings) -> float:
        return settings.unicycle_guard_lag

    def actions(self, velocity, obs, layout, config, settings) -> np.ndarray:
        return unicycle_actions(
            velocity,
            obs,
            layout,
            config,
            settings.endpoint_feedforward,
            settings.endpoint_gain,
            settings.endpoint_speed_share,
        )
