"""The aggregation expert's whole observation-form law in one compiled call for all bars (numba).

``SwarmLawPolicy.body_velocity`` in numpy (``baselines.swarm_law``: ``neighbourhood``,
``local_law``, ``saturation_scale``, ``step_scale``, ``guard_scale``) runs some hundred small
array operations per call whatever N is; at the paper's 10 bars their overhead made the expert
cost several env steps. ``law_velocities`` computes the same for every bar in one call: each
bar reads its own observation row only (decentralised), decodes its slots, runs the law on
them, saturates, picks the Armijo step and applies the clearance guard, with the numpy
reference's formulas. Per bar, the slots go through loops without calls, which the compiler
vectorises (``_closest_many``: ``kernels.closest`` for all slots at once; ``_slot_potentials``).
By default no loop over slots makes a math-library call: norms and distances are ``sqrt(x^2 + y^2)``
and the consensus terms come from each slot's unit direction (``_torque_direct``,
``_slot_potentials_direct``), equal to the reference's to rounding; the Armijo test may then resolve a
rounding-level tie the other way (``tests/baselines/test_expert_actions.py`` allows exactly that). With
``exact`` the reference's library calls (``atan2``, ``hypot``, ``sin``, ``cos``) are made in loops of
their own, every operation and its order kept, so the results are the scalar kernel's and the numpy
reference's bit for bit; the law-only mode (the orchard expert's law) is always exact. The sums run in
numpy's pairwise order (``pairwise_sum``).
Without numba ``kernels.njit`` leaves it plain Python (correct, slow); the policy then uses numpy."""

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
def _torque_direct(cu, su, gain, mode):
    """``_torque`` from the direction (cu, su) = (cos x, sin x): paper gain sin x, nematic gain sin 2x / 2."""
    if mode == PAPER:
        return gain * su
    if mode == NEMATIC:
        return gain * 0.5 * (2.0 * cu * su)
    return 0.0


@kernels.njit(cache=True, error_model="numpy")
def _barrier(d, repulsion, offset, floor):
    """The barrier's share of one slot's potential (``metrics.pair_potential``'s, the same bits)."""
    gap = d - offset
    g = max(gap, floor) if floor > 0 else gap
    barrier = repulsion / g
    if floor > 0 and gap < floor:  # the tangent continuation (numpy adds slope * 0 above the floor)
        barrier = barrier + (-repulsion / (g * g)) * (gap - floor)
    return barrier


@kernels.njit(cache=True, error_model="numpy")
def _potential(d, dtheta, attraction, repulsion, offset, floor, gain, mode):
    """One slot's share of the local potential: ``metrics.pair_potential`` plus ``consensus_potential``."""
    return 0.5 * attraction * d * d + _barrier(d, repulsion, offset, floor) + kernels._phi(dtheta, gain, mode)


@kernels.njit(cache=True, error_model="numpy")
def _slot_potentials(d, dth, rot, present, n_slots, law, phi, terms):
    """``terms[k]`` = ``_potential(d[k], dth[k] - rot, ...)`` in present slots, 0 in empty ones (the same bits):
    the consensus terms (library cosines) in one loop, the rest in a loop without calls, which the compiler
    vectorises. ``law`` as in ``law_velocities``."""
    attraction, repulsion, offset, floor, gain, mode = law[0], law[1], law[2], law[3], law[4], int(law[5])
    for k in range(n_slots):
        phi[k] = kernels._phi(dth[k] - rot, gain, mode) if present[k] else 0.0
    for k in range(n_slots):
        dk = d[k]
        barrier = _barrier(dk, repulsion, offset, floor)
        value = 0.5 * attraction * dk * dk + barrier + phi[k]
        terms[k] = value if present[k] else 0.0


@kernels.njit(cache=True, error_model="numpy")
def _slot_potentials_direct(d, cu, su, cr, sr, present, n_slots, law, terms):
    """``_slot_potentials`` from each slot's relative direction (cos, sin) = (``cu``, ``su``) and the own
    rotation's (``cr``, ``sr``) instead of angles: no library calls, one loop the compiler vectorises.

    With x = theta_j - theta_i - rot, cos x = cu cr + su sr and sin x = su cr - cu sr; paper:
    1 - cos x = sin^2 x / (1 + cos x) where cos x > 0 (no cancellation for aligned bars), else 1 - cos x;
    nematic: (1 - cos 2x) / 4 = sin^2 x / 2. The same values to rounding, not the same bits."""
    attraction, repulsion, offset, floor, gain, mode = law[0], law[1], law[2], law[3], law[4], int(law[5])
    scale = gain if mode == PAPER else (0.5 * gain if mode == NEMATIC else 0.0)
    paper = mode == PAPER
    for k in range(n_slots):
        dk = d[k]
        barrier = _barrier(dk, repulsion, offset, floor)
        c = cu[k] * cr + su[k] * sr
        sn = su[k] * cr - cu[k] * sr
        sq = sn * sn
        one_minus = (sq / (1.0 + c) if c > 0 else 1.0 - c) if paper else sq
        value = 0.5 * attraction * dk * dk + barrier + scale * one_minus
        terms[k] = value if present[k] else 0.0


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
def _closest_many(px, py, cx, cy, h, ax, ay, djx, djy, l_jj, n_slots, d, t, wx, wy, exact=True):
    """``kernels.closest`` of the own bar (midpoint (px, py), direction (cx, cy)) against every slot, with the
    same operations in the same order (so the same bits), split so that the compiler vectorises the arithmetic.

    A slot is given by its end A (``ax``, ``ay``: ``p_j - h_j u_j``), its span ``dj`` = ``2 h_j u_j`` and
    ``l_jj`` = dj . dj. The first loop has no calls and no early exit (selects instead of the scalar
    kernel's branches); the second takes the distances where bars do not cross: ``exact``, ``math.hypot`` (a
    library call, ``kernels.closest``'s bits), else ``sqrt(wx^2 + wy^2)`` (vectorised; within an ulp or two).
    """
    dix, diy = 2.0 * h * cx, 2.0 * h * cy
    aix, aiy = px - h * cx, py - h * cy
    l_ii = dix * dix + diy * diy
    for k in range(n_slots):
        rx = aix - ax[k]
        ry = aiy - ay[k]
        l_ij = dix * djx[k] + diy * djy[k]
        r_i = rx * dix + ry * diy
        r_j = rx * djx[k] + ry * djy[k]
        r_r = rx * rx + ry * ry
        ljj = l_jj[k]
        u0 = min(max(r_j / ljj, 0.0), 1.0)
        u1 = min(max((r_j + l_ij) / ljj, 0.0), 1.0)
        t2 = min(max(-r_i / l_ii, 0.0), 1.0)
        t3 = min(max((l_ij - r_i) / l_ii, 0.0), 1.0)
        # the four candidates of ``kernels.closest`` (t, u) = (0, u0), (1, u1), (t2, 0), (t3, 1), first least wins
        sq0 = r_r + 0.0 * 0.0 * l_ii + u0 * u0 * ljj + 2 * 0.0 * r_i - 2 * u0 * r_j - 2 * 0.0 * u0 * l_ij
        sq1 = r_r + 1.0 * 1.0 * l_ii + u1 * u1 * ljj + 2 * 1.0 * r_i - 2 * u1 * r_j - 2 * 1.0 * u1 * l_ij
        sq2 = r_r + t2 * t2 * l_ii + 0.0 * 0.0 * ljj + 2 * t2 * r_i - 2 * 0.0 * r_j - 2 * t2 * 0.0 * l_ij
        sq3 = r_r + t3 * t3 * l_ii + 1.0 * 1.0 * ljj + 2 * t3 * r_i - 2 * 1.0 * r_j - 2 * t3 * 1.0 * l_ij
        best = np.inf
        tb, ub = 0.0, 0.0
        take = sq0 < best
        best, tb, ub = (sq0 if take else best), (0.0 if take else tb), (u0 if take else ub)
        take = sq1 < best
        best, tb, ub = (sq1 if take else best), (1.0 if take else tb), (u1 if take else ub)
        take = sq2 < best
        best, tb, ub = (sq2 if take else best), (t2 if take else tb), (0.0 if take else ub)
        take = sq3 < best
        tb, ub = (t3 if take else tb), (1.0 if take else ub)
        o_1 = -(dix * ry - diy * rx)
        o_2 = dix * (djy[k] - ry) - diy * (djx[k] - rx)
        o_3 = djx[k] * ry - djy[k] * rx
        o_4 = djx[k] * (ry + diy) - djy[k] * (rx + dix)
        cross = o_1 * o_2 < 0 and o_3 * o_4 < 0
        den = o_3 - o_4 if cross else 1.0
        ex = rx + tb * dix - ub * djx[k]
        ey = ry + tb * diy - ub * djy[k]
        t[k] = o_3 / den if cross else tb
        wx[k] = 0.0 if cross else ex
        wy[k] = 0.0 if cross else ey
        d[k] = -1.0 if cross else 1.0  # a flag for the second loop
    if exact:
        for k in range(n_slots):
            d[k] = math.hypot(wx[k], wy[k]) if d[k] > 0 else 0.0
    else:
        for k in range(n_slots):
            d[k] = math.sqrt(wx[k] * wx[k] + wy[k] * wy[k]) if d[k] > 0 else 0.0


@kernels.njit(cache=True, error_model="numpy")
def law_velocities(obs, fields, n_slots, law, limits, candidates, guard, out, law_only, d_out, rate_out, exact):
    """Fill ``out`` (N, 3) with every bar's saturated, step-controlled, guarded body-frame velocity.

    ``law_only``: stop after the law (``swarm_law.local_law``): ``out`` gets its velocity (before the law
    gain, the saturation, the step-size control and the guard), ``d_out`` (N, K) its distances (inf in
    empty slots) and ``rate_out`` (N, K, 3) the distances' gradients in the own pose (0 in empty slots);
    otherwise they are not touched (pass empty arrays).

    ``obs`` (N, size) float64 (the numpy path's float64 reading of the env's float32 observations).
    ``fields``: ``ObservationLayout.kernel_fields``. ``law``: (attraction, repulsion, barrier offset,
    barrier floor, consensus gain, consensus code, consensus sign, law gain). ``limits``: (max_speed,
    max_turn_rate, dt, Armijo constant). ``candidates``: step fractions, largest first (empty: no
    step-size control). ``guard``: (on, contact radius, horizon, fraction, margin).

    ``exact``: the numpy reference's library calls, so its bits (``atan2`` of each slot's relative orientation,
    then ``sin`` and ``cos`` of it, ``hypot`` for norms and distances). Otherwise the same law from the slots'
    unit directions, without library calls per slot (``_torque_direct``, ``_slot_potentials_direct``,
    ``sqrt`` for ``hypot``): equal to rounding, cheaper, but the Armijo test can resolve a rounding-level tie
    the other way (``tests/baselines/test_expert_actions.py`` accepts exactly those).
    """
    attraction, repulsion, offset, floor, gain = law[0], law[1], law[2], law[3], law[4]
    mode, sign, law_gain = int(law[5]), law[6], law[7]
    max_speed, max_turn, dt, armijo = limits[0], limits[1], limits[2], limits[3]
    f_half, own, slot = fields[F_HALF], fields[F_OWN], fields[F_SLOT]
    f_rel, f_sin, f_cos, f_half_j, f_present = fields[F_REL], fields[F_SIN], fields[F_COS], fields[F_HALF_J], fields[
        F_PRESENT
    ]
    # per slot: the neighbour as the closest-point loop reads it (end A, span, span squared) and its angle
    ax, ay, djx, djy, l_jj = np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(
        n_slots
    )
    rx, ry, dth, d_law = np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots)
    d, t, wx, wy = np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots)
    rate, force = np.empty((3, n_slots)), np.empty(n_slots)  # rate[:, k]: d_dot_k per own (x, y, theta) velocity
    phi = np.empty(n_slots)
    cu, su = np.empty(n_slots), np.empty(n_slots)  # each slot's relative direction (cos, sin of theta_j - theta_i)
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
                norm = math.hypot(cos, sin) if exact else math.sqrt(cos * cos + sin * sin)
                rx[k], ry[k] = obs[n, base + f_rel], obs[n, base + f_rel + 1]
                ux, uy = cos / norm, sin / norm
                hj = obs[n, base + f_half_j]
            else:
                rx[k], ry[k], ux, uy, hj = 0.0, 2.0 * (1.0 + h), 1.0, 0.0, 1.0
            djx[k], djy[k] = 2.0 * hj * ux, 2.0 * hj * uy
            ax[k], ay[k] = rx[k] - hj * ux, ry[k] - hj * uy
            l_jj[k] = djx[k] * djx[k] + djy[k] * djy[k]
            cu[k], su[k] = ux, uy
        if exact:
            for k in range(n_slots):
                base = own + k * slot
                dth[k] = math.atan2(obs[n, base + f_sin], obs[n, base + f_cos])
        # ---- the law (``local_law``): distances, own-pose gradients, pair forces, consensus
        _closest_many(0.0, 0.0, 1.0, 0.0, h, ax, ay, djx, djy, l_jj, n_slots, d, t, wx, wy, exact)
        if exact:
            for k in range(n_slots):  # the consensus torques (library sines)
                terms[k] = _torque(dth[k], gain, mode) if present[k] else 0.0
        else:
            for k in range(n_slots):
                terms[k] = _torque_direct(cu[k], su[k], gain, mode) if present[k] else 0.0
        for k in range(n_slots):  # normals, own-pose rates and pair forces, without calls (vectorised)
            dk = d[k]
            nx = wx[k] / dk if dk > 0 else 0.0
            ny = wy[k] / dk if dk > 0 else 1.0
            gap = dk - offset
            g = max(gap, floor) if floor > 0 else gap
            force[k] = attraction * dk + (-repulsion / (g * g))
            rate[0, k] = nx if present[k] else 0.0
            rate[1, k] = ny if present[k] else 0.0
            rate[2, k] = h * (2.0 * t[k] - 1.0) * ny if present[k] else 0.0
            d_law[k] = dk if present[k] else np.inf  # an empty slot's clearance is unbounded: the guard ignores it
        for k in range(n_slots):  # an observed overlap: back away from the neighbour's midpoint (``overlap_normal``)
            if present[k] and not d[k] > 0:
                norm = math.hypot(rx[k], ry[k])
                nx, ny = (-rx[k] / norm, -ry[k] / norm) if norm > 0 else (0.0, 1.0)
                rate[0, k], rate[1, k], rate[2, k] = nx, ny, h * (2.0 * t[k] - 1.0) * ny
        vx, vy, vw = 0.0, 0.0, 0.0
        for k in range(n_slots):  # summed in slot order, as before
            if present[k]:
                vx += force[k] * rate[0, k]
                vy += force[k] * rate[1, k]
                vw += force[k] * rate[2, k]
        vx, vy, vw = -vx, -vy, -vw + sign * pairwise_sum(terms, n_slots)
        if law_only:
            out[n, 0], out[n, 1], out[n, 2] = vx, vy, vw
            for k in range(n_slots):
                d_out[n, k] = d_law[k]
                rate_out[n, k, 0], rate_out[n, k, 1], rate_out[n, k, 2] = rate[0, k], rate[1, k], rate[2, k]
            continue
        vx, vy, vw = law_gain * vx, law_gain * vy, law_gain * vw
        # ---- saturation (``saturation_scale``)
        excess = max(math.sqrt(vx * vx + vy * vy) / max_speed, abs(vw) / max_turn)
        s = 1.0 / max(1.0, excess)
        vx, vy, vw = vx * s, vy * s, vw * s
        # ---- step-size control (``step_scale``): the largest candidate with sufficient decrease
        if len(candidates):
            if exact:
                _slot_potentials(d_law, dth, 0.0, present, n_slots, law, phi, terms)
            else:
                _slot_potentials_direct(d_law, cu, su, 1.0, 0.0, present, n_slots, law, terms)
            now = pairwise_sum(terms, n_slots)
            speed_sq = vx * vx + vy * vy + vw * vw
            scale = 0.0
            for c in range(len(candidates)):
                tau = candidates[c]
                step = tau * dt
                px, py, rot = step * vx, step * vy, step * vw
                cr, sr = math.cos(rot), math.sin(rot)
                _closest_many(px, py, cr, sr, h, ax, ay, djx, djy, l_jj, n_slots, d, t, wx, wy, exact)
                if exact:
                    _slot_potentials(d, dth, rot, present, n_slots, law, phi, terms)
                else:
                    _slot_potentials_direct(d, cu, su, cr, sr, present, n_slots, law, terms)
                value = pairwise_sum(terms, n_slots)
                if value <= now - armijo * tau * dt * speed_sq:
                    scale = tau
                    break
            vx, vy, vw = vx * scale, vy * scale, vw * scale
        # ---- clearance guard (``guard_scale``)
        if guard[0] > 0:
            factor = 1.0
            for k in range(n_slots):
                closing = -(rate[0, k] * vx + rate[1, k] * vy + rate[2, k] * vw)
                allowed = guard[3] * 0.5 * max(d_law[k] - 2.0 * guard[1] - guard[4], 0.0) / guard[2]
                if closing > allowed:
                    factor = min(factor, allowed / closing)
            vx, vy, vw = vx * factor, vy * factor, vw * factor
        out[n, 0], out[n, 1], out[n, 2] = vx, vy, vw


def expert_velocities(obs, kernel_args, exact: bool = False) -> np.ndarray:
    """``law_velocities`` for stacked observations (N, size): the whole expert's (N, 3) body-frame velocities.
    ``kernel_args``: the arguments after the observations (``SwarmLawPolicy._law_kernel_args``); ``exact``:
    the numpy reference's library calls (its bits; see ``law_velocities``)."""
    obs = np.asarray(obs, dtype=float)  # as the numpy path reads them (numba's float32 reads differ)
    out = np.empty((len(obs), 3))
    law_velocities(obs, *kernel_args, out, False, np.empty((0, 0)), np.empty((0, 0, 3)), exact)
    return out


def law_terms(obs, kernel_args):
    """``law_velocities``' law-only mode for stacked observations (N, size): ``swarm_law.local_law``'s
    (velocity (N, 3), d (N, K), rate (N, K, 3)), with 0 rates in empty slots."""
    obs = np.asarray(obs, dtype=float)
    n, k = len(obs), kernel_args[1]
    out = (np.empty((n, 3)), np.empty((n, k)), np.empty((n, k, 3)))
    law_velocities(obs, *kernel_args, out[0], True, out[1], out[2], True)
    return out
