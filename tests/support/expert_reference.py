"""A frozen numpy copy of the aggregation expert's body velocity, with the rounding margins of its Armijo decisions.

The oracle of ``tests/baselines/test_expert_actions.py`` for the compiled expert's default mode, which
computes the same law with cheaper formulas (``baselines.law_kernel.law_velocities``, ``exact=False``): equal
to rounding, but where the recorded expert's Armijo test (step-size control) was decided by a rounding-level
margin, the cheaper sums can decide it the other way. This copy is the expert as recorded
(``tests/data/record_expert_actions.py``; the test checks that it reproduces the recorded actions) and
reports, per bar, every candidate's Armijo slack, the rounding margin of that comparison, and which step
factors a computation equal to rounding may pick. It uses only the env's geometry and metrics
(``barswarm_env``), not ``baselines``' law, so that changes to the expert cannot move the oracle.

Rounding margin of candidate c (stated bound): ``MARGIN_ULPS`` eps times the sum of the magnitudes of
every piece the two potentials add up (per present slot a d^2 / 2, |barrier|, |k_c|, for the potential now
and after the step), plus the Armijo term. A decision whose |slack| is within it is a tie.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from barswarm_env.geometry import segment_closest, unit
from barswarm_env.metrics import barrier_of, consensus_potential, consensus_torque, pair_force, pair_potential
from barswarm_env.observations import NEIGHBOR

#: Sufficient-decrease constant of the recorded expert's step-size control.
ARMIJO = 0.1
#: A tie: |Armijo slack| within this many eps of the magnitudes summed (see the module docstring).
MARGIN_ULPS = 16
EPS = np.finfo(float).eps


@dataclass(frozen=True)
class ReferenceStep:
    """The reference's view of one observation batch (N bars, T step candidates)."""

    saturated: np.ndarray  # (N, 3) the saturated law before the step-size control
    d: np.ndarray  # (N, K) law distances, inf in empty slots
    rate: np.ndarray  # (N, K, 3) the distances' gradients in the own pose
    slack: np.ndarray  # (N, T) threshold - value: >= 0 passes the Armijo test
    margin: np.ndarray  # (N, T) rounding margin of each comparison
    scale: np.ndarray  # (N,) the recorded rule's factor (first candidate with slack >= 0, else 0)
    options: np.ndarray  # (N, T + 1) bool: factors (candidates, then 0) some rounding-equal computation picks


def _barrier(config, settings):
    offset, floor = barrier_of(config)
    return offset, (floor if floor > 0 else settings.distance_floor)


def _decode(obs, layout):
    nb = layout.neighbor_block(obs)
    present = nb[..., NEIGHBOR.present][..., 0] > 0.5
    h_i = obs[..., layout.own_half_length]
    sin, cos = nb[..., NEIGHBOR.rel_orientation][..., 0], nb[..., NEIGHBOR.rel_orientation][..., 1]
    far = np.broadcast_to(2.0 * (1.0 + h_i), present.shape)
    rel = np.where(present[..., None], nb[..., NEIGHBOR.rel_position], np.stack((0 * far, far), axis=-1))
    norm = np.where(present, np.hypot(cos, sin), 1.0)
    u_j = np.where(present[..., None], np.stack((cos, sin), axis=-1) / norm[..., None], (1.0, 0.0))
    h_j = np.where(present, nb[..., NEIGHBOR.half_length][..., 0], 1.0)
    return rel, u_j, h_i, h_j, np.arctan2(sin, cos), present


def _distances(disp, rel, u_j, h_i, h_j):
    """segment_closest of the own bar displaced by ``disp`` (N, T, 3) against every slot: (d, t, w) (N, T, K)."""
    p_i, u_i = disp[:, :, None, :2], unit(disp[:, :, None, 2])
    d, t, _, w = segment_closest(p_i, u_i, h_i[:, None, :], rel[:, None], u_j[:, None], h_j[:, None])
    return d, t, w


def _potential(d, dtheta, rot, present, config, barrier):
    """(sum, sum of magnitudes) of the local potential's pieces (N, T) at distances d (N, T, K)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        pair = pair_potential(d, config.attraction, config.repulsion, *barrier)
        value = pair + consensus_potential(dtheta[:, None, :] - rot, config.consensus_gain, config.consensus)
        size = 0.5 * config.attraction * d * d + np.abs(pair - 0.5 * config.attraction * d * d)
    size = size + abs(config.consensus_gain)
    mask = present[:, None, :]
    return np.where(mask, value, 0.0).sum(axis=-1), np.where(mask, size, 0.0).sum(axis=-1)


def reference_step(obs, policy) -> ReferenceStep:
    """The recorded expert's law, saturation and Armijo decisions on ``obs`` (N, size), for ``policy``'s
    env and settings (its law gain, guard horizon and margin are configuration, read from it)."""
    obs = np.asarray(obs, dtype=float)
    cfg, settings = policy.config, policy.settings
    barrier = _barrier(cfg, settings)
    rel, u_j, h_i, h_j, dtheta, present = _decode(obs, policy.layout)
    n = len(obs)
    d, t, w = (x[:, 0] for x in _distances(np.zeros((n, 1, 3)), rel, u_j, h_i, h_j))
    normal = w / np.where(d > 0, d, 1.0)[..., None]
    norm = np.hypot(rel[..., 0], rel[..., 1])
    away = np.where((norm > 0)[..., None], -rel / np.where(norm > 0, norm, 1.0)[..., None], (0.0, 1.0))
    normal = np.where((d > 0)[..., None], normal, away)
    rate = np.concatenate((normal, (h_i * (2.0 * t - 1.0) * normal[..., 1])[..., None]), axis=-1)
    d_safe = np.where(present, d, 1.0)
    force = np.where(present, pair_force(d_safe, cfg.attraction, cfg.repulsion, *barrier), 0.0)
    velocity = -np.einsum("nk,nkc->nc", force, rate)
    sign = -1.0 if settings.printed_sign else 1.0
    torque = np.where(present, consensus_torque(dtheta, cfg.consensus_gain, cfg.consensus), 0.0)
    velocity[:, 2] += sign * torque.sum(axis=-1)
    velocity = policy.adapter.law_gain(settings) * velocity
    excess = np.maximum(np.linalg.norm(velocity[:, :2], axis=-1) / cfg.max_speed,
                        np.abs(velocity[:, 2]) / cfg.max_turn_rate)  # fmt: skip
    velocity = velocity / np.maximum(1.0, excess)[:, None]
    taus = np.asarray(settings.step_candidates, dtype=float)
    if not len(taus):  # no step-size control: factor 1, no decision
        empty = np.zeros((n, 0))
        rate = np.where(present[..., None], rate, 0.0)
        d_law, one = np.where(present, d, np.inf), np.ones((n, 1), bool)
        return ReferenceStep(velocity, d_law, rate, empty, empty, np.ones(n), one)
    now, now_size = _potential(d_safe[:, None, :], dtheta, 0.0, present, cfg, barrier)
    speed_sq = np.einsum("nc,nc->n", velocity, velocity)
    disp = (taus * cfg.dt)[None, :, None] * velocity[:, None, :]
    value, size = _potential(_distances(disp, rel, u_j, h_i, h_j)[0], dtheta, disp[..., 2:3], present, cfg, barrier)
    armijo = (ARMIJO * taus * cfg.dt) * speed_sq[:, None]
    slack = (now - armijo) - value
    margin = MARGIN_ULPS * EPS * (now_size + size + armijo)
    passes = slack >= 0
    first = np.argmax(passes, axis=1)
    scale = np.where(passes.any(axis=1), taus[first], 0.0)
    sure, maybe = slack > margin, slack >= -margin
    blocked = np.cumsum(sure, axis=1) - sure  # a sure pass before candidate c: c is never reached
    options = np.concatenate((maybe & (blocked == 0), ~sure.any(axis=1, keepdims=True)), axis=1)
    return ReferenceStep(velocity, np.where(present, d, np.inf), np.where(present[..., None], rate, 0.0),
                         slack, margin, scale, options)  # fmt: skip


def guarded(ref: ReferenceStep, scale, policy) -> np.ndarray:
    """The body velocity (N, 3) after the step factor ``scale`` (N,) and the recorded clearance guard."""
    velocity = ref.saturated * np.asarray(scale, dtype=float)[:, None]
    settings = policy.settings
    if not settings.clearance_guard:
        return velocity
    closing = -np.einsum("nkc,nc->nk", ref.rate, velocity)
    allowed = settings.guard_fraction * 0.5 * np.maximum(
        ref.d - 2.0 * policy.config.contact_radius - policy.guard_margin, 0.0) / policy.guard_horizon  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(closing > allowed, allowed / closing, 1.0)
    return velocity * np.min(ratio, axis=-1, initial=1.0)[:, None]


def candidate_factors(policy) -> np.ndarray:
    """The factors ``ReferenceStep.options`` columns stand for: the step candidates, then 0 (none: 1)."""
    taus = np.asarray(policy.settings.step_candidates, dtype=float)
    return np.append(taus, 0.0) if len(taus) else np.ones(1)
