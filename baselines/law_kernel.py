"""The aggregation expert's whole observation-form law in one compiled loop over bars (numba).

``SwarmLawPolicy.body_velocity`` in numpy (``baselines.swarm_law``: ``neighbourhood``,
``local_law``, ``saturation_scale``, ``step_scale``, ``guard_scale``) runs some hundred small
array operations per call whatever N is; at the paper's 10 bars their overhead made the expert
cost several env steps. ``law_velocities`` computes the same for every bar in one fused loop:
each bar reads its own observation row only (decentralised), decodes its slots, runs the law
on them through the env's scalar ``kernels.closest``, saturates, picks the Armijo step and
applies the clearance guard, with the same formulas and the same order of operations as the
numpy reference (``tests/test_expert_actions.py`` checks both against recorded actions).
Without numba ``kernels.njit`` leaves it plain Python (correct, slow); the policy then uses numpy.
"""

from __future__ import annotations

import math

import numpy as np

from barswarm_env import kernels
from barswarm_env.consensus import NEMATIC, PAPER

#: Positions in ``ObservationLayout.kernel_fields`` (own velocity, own half length, own size, slot
#: size, then the slot's rel_position, sin, cos, distance, half_length, present).
F_HALF, F_OWN, F_SLOT, F_REL, F_SIN, F_COS, F_HALF_J, F_PRESENT = 1, 2, 3, 4, 5, 6, 8, 9
#: numpy's pairwise summation block (``PW_BLOCKSIZE`` in its loops): sums up to this long use 8 partial sums.
PAIRWISE_BLOCK = 128


@kernels.njit(cache=True, error_model="numpy")
def _torque(x, gain, mode):
    """Scalar ``consensus.MODES[...].torque`` (x = theta_j - theta_i)."""
    if mode == PAPER:
        return gain * math.sin(x)
    if mode == NEMATIC:
        return gain * 0.5 * math.sin(2.0 * x)
    return 0.0


@kernels.njit(cache=True, error_model="numpy")
def _potential(d, dtheta, attraction, repulsion, offset, floor, gain, mode):
    """One slot's share of the local potential: ``metrics.pair_potential`` plus ``consensus_potential``."""
    gap = d - offset
    g = max(gap, floor) if floor > 0 else gap
    barrier = repulsion / g
    if floor > 0 and gap < floor:  # the tangent continuation (numpy adds slope * 0 above the floor)
        barrier = barrier + (-repulsion / (g * g)) * (gap - floor)
    return 0.5 * attraction * d * d + barrier + kernels._phi(dtheta, gain, mode)


@kernels.njit(cache=True, error_model="numpy")
def _block_sum(a, start, n):
    """numpy's sum of ``a[start:start + n]`` for n <= ``PAIRWISE_BLOCK``: 8 partial sums, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    while i < n - n % 8:
        b = start + i
        r0, r1, r2, r3 = r0 + a[b], r1 + a[b + 1], r2 + a[b + 2], r3 + a[b + 3]
        r4, r5, r6, r7 = r4 + a[b + 4], r5 + a[b + 5], r6 + a[b + 6], r7 + a[b + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@kernels.njit(cache=True, error_model="numpy")
def pairwise_sum(a, n):
    """``a[:n].sum()`` in numpy's order (pairwise: halves, each a multiple of 8 long, down to blocks of at
    most ``PAIRWISE_BLOCK``), so that the Armijo test compares the very sums of the numpy path.
    Iterative (an explicit stack): numba's on-disk cache does not hold recursive functions safely."""
    if n <= PAIRWISE_BLOCK:
        return _block_sum(a, 0, n)
    start, size, stage = np.empty(64, np.int64), np.empty(64, np.int64), np.empty(64, np.int64)
    partial = np.empty(64)
    start[0], size[0], stage[0] = 0, n, 0
    top, done = 1, 0
    while top > 0:
        s, m = start[top - 1], size[top - 1]
        if m <= PAIRWISE_BLOCK:
            partial[done] = _block_sum(a, s, m)
            done += 1
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if stage[top - 1] < 2:  # push the left half, then the right one
            first = stage[top - 1] == 0
            stage[top - 1] += 1
            start[top], size[top], stage[top] = (s, half, 0) if first else (s + half, m - half, 0)
            top += 1
        else:  # both halves summed: combine them
            partial[done - 2] = partial[done - 2] + partial[done - 1]
            done -= 1
            top -= 1
    return partial[0]


@kernels.njit(cache=True, error_model="numpy")
def law_velocities(obs, fields, n_slots, law, limits, candidates, guard, out):
    """Fill ``out`` (N, 3) with every bar's saturated, step-controlled, guarded body-frame velocity.

    ``obs`` (N, size) float64 (the numpy path's float64 reading of the env's float32 observations).
    ``fields``: ``ObservationLayout.kernel_fields``. ``law``: (attraction, repulsion, barrier offset,
    barrier floor, consensus gain, consensus code, consensus sign, law gain). ``limits``: (max_speed,
    max_turn_rate, dt, Armijo constant). ``candidates``: step fractions, largest first (empty: no
    step-size control). ``guard``: (on, contact radius, horizon, fraction, margin).
    """
    attraction, repulsion, offset, floor, gain = law[0], law[1], law[2], law[3], law[4]
    mode, sign, law_gain = int(law[5]), law[6], law[7]
    max_speed, max_turn, dt, armijo = limits[0], limits[1], limits[2], limits[3]
    f_half, own, slot = fields[F_HALF], fields[F_OWN], fields[F_SLOT]
    f_rel, f_sin, f_cos, f_half_j, f_present = fields[F_REL], fields[F_SIN], fields[F_COS], fields[F_HALF_J], fields[
        F_PRESENT
    ]
    rx, ry, ux, uy = np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots)
    hj, dth, d_law = np.empty(n_slots), np.empty(n_slots), np.empty(n_slots)
    rate = np.empty((n_slots, 3))
    terms = np.empty(n_slots)  # the slots' potentials (0 in empty slots), summed as numpy sums them
    present = np.empty(n_slots, np.bool_)
    for n in range(obs.shape[0]):
        h = obs[n, f_half]
        # ---- the slots (``swarm_law.neighbourhood``), empty ones as a harmless stand-in bar
        for k in range(n_slots):
            base = own + k * slot
            sin, cos = obs[n, base + f_sin], obs[n, base + f_cos]
            present[k] = obs[n, base + f_present] > 0.5
            if present[k]:
                norm = math.hypot(cos, sin)
                rx[k], ry[k] = obs[n, base + f_rel], obs[n, base + f_rel + 1]
                ux[k], uy[k] = cos / norm, sin / norm
                hj[k] = obs[n, base + f_half_j]
            else:
                rx[k], ry[k], ux[k], uy[k], hj[k] = 0.0, 2.0 * (1.0 + h), 1.0, 0.0, 1.0
            dth[k] = math.atan2(sin, cos)
        # ---- the law (``local_law``): distances, own-pose gradients, pair forces, consensus
        vx, vy, vw = 0.0, 0.0, 0.0
        for k in range(n_slots):
            terms[k] = 0.0
            if not present[k]:  # its clearance is unbounded (d = inf): the guard ignores its rate
                rate[k, 0], rate[k, 1], rate[k, 2] = 0.0, 0.0, 0.0
                d_law[k] = np.inf
                continue
            d, t, _, wx, wy = kernels.closest(0.0, 0.0, 1.0, 0.0, h, rx[k], ry[k], ux[k], uy[k], hj[k])
            if d > 0:
                nx, ny = wx / d, wy / d
            else:  # an observed overlap: back away from the neighbour's midpoint (``robust_sensing.overlap_normal``)
                norm = math.hypot(rx[k], ry[k])
                nx, ny = (-rx[k] / norm, -ry[k] / norm) if norm > 0 else (0.0, 1.0)
            rate[k, 0], rate[k, 1], rate[k, 2] = nx, ny, h * (2.0 * t - 1.0) * ny
            gap = d - offset
            g = max(gap, floor) if floor > 0 else gap
            force = attraction * d + (-repulsion / (g * g))
            vx += force * rate[k, 0]
            vy += force * rate[k, 1]
            vw += force * rate[k, 2]
            terms[k] = _torque(dth[k], gain, mode)
            d_law[k] = d
        vx, vy, vw = -vx, -vy, -vw + sign * pairwise_sum(terms, n_slots)
        vx, vy, vw = law_gain * vx, law_gain * vy, law_gain * vw
        # ---- saturation (``saturation_scale``)
        excess = max(math.sqrt(vx * vx + vy * vy) / max_speed, abs(vw) / max_turn)
        s = 1.0 / max(1.0, excess)
        vx, vy, vw = vx * s, vy * s, vw * s
        # ---- step-size control (``step_scale``): the largest candidate with sufficient decrease
        if len(candidates):
            for k in range(n_slots):
                terms[k] = 0.0
                if present[k]:
                    terms[k] = _potential(d_law[k], dth[k], attraction, repulsion, offset, floor, gain, mode)
            now = pairwise_sum(terms, n_slots)
            speed_sq = vx * vx + vy * vy + vw * vw
            scale = 0.0
            for c in range(len(candidates)):
                tau = candidates[c]
                step = tau * dt
                px, py, rot = step * vx, step * vy, step * vw
                cx, cy = math.cos(rot), math.sin(rot)
                for k in range(n_slots):
                    terms[k] = 0.0
                    if present[k]:
                        d = kernels.closest(px, py, cx, cy, h, rx[k], ry[k], ux[k], uy[k], hj[k])[0]
                        terms[k] = _potential(d, dth[k] - rot, attraction, repulsion, offset, floor, gain, mode)
                value = pairwise_sum(terms, n_slots)
                if value <= now - armijo * tau * dt * speed_sq:
                    scale = tau
                    break
            vx, vy, vw = vx * scale, vy * scale, vw * scale
        # ---- clearance guard (``guard_scale``)
        if guard[0] > 0:
            factor = 1.0
            for k in range(n_slots):
                closing = -(rate[k, 0] * vx + rate[k, 1] * vy + rate[k, 2] * vw)
                allowed = guard[3] * 0.5 * max(d_law[k] - 2.0 * guard[1] - guard[4], 0.0) / guard[2]
                if closing > allowed:
                    factor = min(factor, allowed / closing)
            vx, vy, vw = vx * factor, vy * factor, vw * factor
        out[n, 0], out[n, 1], out[n, 2] = vx, vy, vw
