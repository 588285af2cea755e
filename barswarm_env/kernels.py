"""Compiled (numba) kernels for the env's step: pair geometry, neighbour search, observations, J shares.

These compute exactly what ``geometry.segment_closest``, ``graph``,
``observations.build_observations`` and ``metrics.edge_potential`` /
``agent_shares`` compute with numpy (the reference; ``tests/barswarm_env/test_kernels.py``
checks that the two agree), but fused into a few loops with no temporaries, so
that an env step costs little more than its physics. Compiled on first use
and cached on disk (``cache=True``), so later imports are fast.

``AVAILABLE`` is False when numba is not installed (``pip install "barswarm[fast]"``);
the env then uses the numpy path.
"""

from __future__ import annotations

import math

import numpy as np

from .consensus import MODES, NEMATIC, PAPER

try:
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without the extra
    AVAILABLE = False

    def njit(*args, **kwargs):
        def wrap(fn):
            return fn

        return wrap if not args or not callable(args[0]) else args[0]


#: Consensus mode name -> the ``_phi`` branch computing it (from the ``consensus`` registry).
CONSENSUS_CODES = {name: mode.code for name, mode in MODES.items()}
#: Fields of ``closest``'s result tuple (d, t, u, wx, wy), for callers that store it in an array.
CLOSEST_D, CLOSEST_T, CLOSEST_U, CLOSEST_W, CLOSEST_SIZE = 0, 1, 2, slice(3, 5), 5


@njit(cache=True, error_model="numpy")
def closest(px_i, py_i, ux_i, uy_i, h_i, px_j, py_j, ux_j, uy_j, h_j):
    """Scalar segment_closest: (d, t, u, wx, wy), same candidates and ties as the numpy version."""
    dix, diy = 2.0 * h_i * ux_i, 2.0 * h_i * uy_i
    djx, djy = 2.0 * h_j * ux_j, 2.0 * h_j * uy_j
    rx = (px_i - h_i * ux_i) - (px_j - h_j * ux_j)
    ry = (py_i - h_i * uy_i) - (py_j - h_j * uy_j)
    l_ii = dix * dix + diy * diy
    l_jj = djx * djx + djy * djy
    l_ij = dix * djx + diy * djy
    r_i = rx * dix + ry * diy
    r_j = rx * djx + ry * djy
    r_r = rx * rx + ry * ry
    best_sq = np.inf
    t = 0.0
    u = 0.0
    for c in range(4):
        if c == 0:
            tc, uc = 0.0, min(max(r_j / l_jj, 0.0), 1.0)
        elif c == 1:
            tc, uc = 1.0, min(max((r_j + l_ij) / l_jj, 0.0), 1.0)
        elif c == 2:
            tc, uc = min(max(-r_i / l_ii, 0.0), 1.0), 0.0
        else:
            tc, uc = min(max((l_ij - r_i) / l_ii, 0.0), 1.0), 1.0
        sq = r_r + tc * tc * l_ii + uc * uc * l_jj + 2 * tc * r_i - 2 * uc * r_j - 2 * tc * uc * l_ij
        if sq < best_sq:
            best_sq, t, u = sq, tc, uc
    o_1 = -(dix * ry - diy * rx)
    o_2 = dix * (djy - ry) - diy * (djx - rx)
    o_3 = djx * ry - djy * rx
    o_4 = djx * (ry + diy) - djy * (rx + dix)
    if o_1 * o_2 < 0 and o_3 * o_4 < 0:
        return 0.0, o_3 / (o_3 - o_4), o_1 / (o_1 - o_2), 0.0, 0.0
    wx = rx + t * dix - u * djx
    wy = ry + t * diy - u * djy
    return math.hypot(wx, wy), t, u, wx, wy


@njit(cache=True, error_model="numpy")
def edge_distances(pos, ux, uy, h, ei, ej, out):
    """Segment distance of every listed pair into ``out``."""
    for k in range(len(ei)):
        i, j = ei[k], ej[k]
        out[k] = closest(pos[i, 0], pos[i, 1], ux[i], uy[i], h[i], pos[j, 0], pos[j, 1], ux[j], uy[j], h[j])[0]


@njit(cache=True, error_model="numpy")
def grid_candidates(pos, h, radius):
    """Pairs i < j whose midpoints are within ``radius + h_i + h_j``, by a uniform grid (O(N) at fixed density)."""
    n = len(pos)
    reach = radius + 2.0 * h.max()
    cell = max(reach, 1e-9)
    x0, y0 = pos[:, 0].min(), pos[:, 1].min()
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for k in range(n):
        cx[k] = int((pos[k, 0] - x0) / cell)
        cy[k] = int((pos[k, 1] - y0) / cell)
    width = cx.max() + 1
    height = cy.max() + 1
    key = cy * width + cx
    order = np.argsort(key, kind="mergesort")
    sorted_keys = key[order]
    n_cells = width * height
    dense = n_cells <= 4 * n + 1024  # a start table per cell, else binary search in the sorted keys
    start = np.zeros(n_cells + 1 if dense else 1, np.int64)
    if dense:
        for k in range(n):
            start[key[k] + 1] += 1
        for c in range(n_cells):
            start[c + 1] += start[c]
    cap = 16 * n + 16
    out_i = np.empty(cap, np.int64)
    out_j = np.empty(cap, np.int64)
    m = 0
    for i in range(n):
        for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, height)):
            for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, width)):
                c = gy * width + gx
                if dense:
                    lo, hi = start[c], start[c + 1]
                else:
                    lo, hi = _lower_bound(sorted_keys, c), _lower_bound(sorted_keys, c + 1)
                for s in range(lo, hi):
                    j = order[s]
                    if j <= i:
                        continue
                    dxm = pos[i, 0] - pos[j, 0]
                    dym = pos[i, 1] - pos[j, 1]
                    lim = radius + h[i] + h[j]
                    if dxm * dxm + dym * dym <= lim * lim:
                        if m == cap:
                            cap *= 2
                            out_i = _grow(out_i, cap)
                            out_j = _grow(out_j, cap)
                        out_i[m] = i
                        out_j[m] = j
                        m += 1
    # sort pairs (i, j) lexicographically for a stable, index-ordered edge list
    idx = np.argsort(out_i[:m] * n + out_j[:m], kind="mergesort")
    return out_i[:m][idx], out_j[:m][idx]


@njit(cache=True, error_model="numpy")
def proximity_edges(state, cols, h, radius, ei, ej, edges):
    """The pairs of ``grid_candidates`` whose segment distance is at most ``radius``, into ``ei``, ``ej`` and
    ``edges`` (E, 2) (their first E rows); returns E, or minus the number of candidates when the buffers are
    shorter than that (nothing written: call again with buffers that long).

    The bars are the rows of ``state`` (``cols`` is ``columns.KERNEL_COLUMNS``), their orientations
    wrapped as ``refresh`` wraps them; in the candidates' order; the distance test is
    ``edge_distances``' (a NaN distance is no edge). Filling buffers the caller keeps, not returning
    new arrays: numba boxes a returned array at about 1 us each.
    """
    c_x, c_y, c_angle = cols[0], cols[1], cols[2]
    n = len(state)
    pos = np.empty((n, 2))
    ux = np.empty(n)
    uy = np.empty(n)
    for i in range(n):
        theta = wrap(state[i, c_angle])
        ux[i], uy[i] = math.cos(theta), math.sin(theta)
        pos[i, 0], pos[i, 1] = state[i, c_x], state[i, c_y]
    return _edges_within(pos, ux, uy, h, radius, ei, ej, edges, np.empty(len(ei)))


@njit(cache=True, error_model="numpy")
def _edges_within(pos, ux, uy, h, radius, ei, ej, edges, d):
    """``proximity_edges`` of bars at ``pos`` with unit directions (``ux``, ``uy``), the kept edges' distances
    into ``d`` too (at least as long as ``ei``)."""
    ci, cj = grid_candidates(pos, h, radius)
    if len(ci) > len(ei) or len(ci) > len(ej) or len(ci) > len(edges) or len(ci) > len(d):
        return -len(ci)
    m = 0
    for k in range(len(ci)):
        i, j = ci[k], cj[k]
        dk = closest(pos[i, 0], pos[i, 1], ux[i], uy[i], h[i], pos[j, 0], pos[j, 1], ux[j], uy[j], h[j])[0]
        if dk <= radius:
            ei[m] = i
            ej[m] = j
            edges[m, 0] = i
            edges[m, 1] = j
            d[m] = dk
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def _lower_bound(arr, value):
    """First index of sorted ``arr`` whose entry is >= value (scalar binary search, no allocation)."""
    lo, hi = 0, len(arr)
    while lo < hi:
        mid = (lo + hi) // 2
        if arr[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def _grow(arr, cap):
    new = np.empty(cap, arr.dtype)
    new[: len(arr)] = arr
    return new


@njit(cache=True, error_model="numpy")
def _phi(x, gain, mode):
    """Scalar ``consensus.MODES[...].potential``, by the mode's code."""
    if mode == PAPER:
        return gain * (1.0 - math.cos(x))
    if mode == NEMATIC:
        return gain * 0.25 * (1.0 - math.cos(2.0 * x))
    return 0.0


@njit(cache=True, error_model="numpy")
def _barrier(d, repulsion, offset, floor):
    """Scalar metrics.barrier_terms value: b / (d - offset), tangent-continued below ``floor``."""
    gap = d - offset
    if gap < floor:
        return repulsion / floor - repulsion / (floor * floor) * (gap - floor)
    return repulsion / gap


@njit(cache=True, error_model="numpy")
def shares_and_observations(
    pos, frame, theta, vel, h, ei, ej, d, n_slots, fields, attraction, repulsion, offset, floor, gain, mode,
    shares, obs,
):  # fmt: skip
    """Fill ``shares`` (N,) with each agent's half of its edges' potential and ``obs`` (N, size); return J.

    ``fields`` is ``ObservationLayout.kernel_fields``: where each observed quantity goes; ``frame`` (2, N) the cos
    and sin of each bar's body angle.
    """
    f_v, f_h, own, slot = fields[0], fields[1], fields[2], fields[3]
    f_rel, f_sin, f_cos, f_dist, f_half, f_present = fields[4], fields[5], fields[6], fields[7], fields[8], fields[9]
    n = len(pos)
    shares[:] = 0.0
    total = 0.0
    degree = np.zeros(n + 1, np.int64)
    # Each edge's relative orientation once, when the slots would take it more often than the edges (a small
    # or complete swarm): sin (theta_j - theta_i) and cos, which both ends read (sin is odd and cos even in
    # the math library, bit for bit), and the paper's consensus term reads the same cos. Both of the same
    # argument, so that the compiler makes them one sincos call (cos(theta_j - theta_i) is cos(x) bit for bit).
    per_edge = len(ei) <= n * n_slots
    edge_sin = np.empty(len(ei) if per_edge else 0)
    edge_cos = np.empty(len(ei) if per_edge else 0)
    for k in range(len(ei)):
        barrier = _barrier(d[k], repulsion, offset, floor)
        x = theta[ei[k]] - theta[ej[k]]
        if per_edge:
            edge_sin[k] = math.sin(theta[ej[k]] - theta[ei[k]])
            edge_cos[k] = c = math.cos(theta[ej[k]] - theta[ei[k]])
            consensus = gain * (1.0 - c) if mode == PAPER else _phi(x, gain, mode)
        else:
            consensus = _phi(x, gain, mode)
        value = 0.5 * attraction * d[k] * d[k] + barrier + consensus
        shares[ei[k]] += 0.5 * value
        shares[ej[k]] += 0.5 * value
        total += value
        degree[ei[k] + 1] += 1
        degree[ej[k] + 1] += 1
    start = np.cumsum(degree)
    fill = start[:-1].copy()
    nbr = np.empty(2 * len(ei), np.int64)
    nd = np.empty(2 * len(ei))
    ne = np.empty(2 * len(ei) if per_edge else 0, np.int64)  # the edge, k seen from ei[k], -k - 1 from ej[k]
    for k in range(len(ei)):
        i, j = ei[k], ej[k]
        nbr[fill[i]] = j
        nd[fill[i]] = d[k]
        nbr[fill[j]] = i
        nd[fill[j]] = d[k]
        if per_edge:
            ne[fill[i]] = k
            ne[fill[j]] = -k - 1
        fill[i] += 1
        fill[j] += 1
    obs[:] = 0.0
    best = np.empty(n_slots, np.int64)
    best_d = np.empty(n_slots)
    best_e = np.empty(n_slots, np.int64)
    for i in range(n):
        c, s = frame[0, i], frame[1, i]
        obs[i, f_v] = c * vel[i, 0] + s * vel[i, 1]
        obs[i, f_v + 1] = c * vel[i, 1] - s * vel[i, 0]
        obs[i, f_v + 2] = vel[i, 2]
        obs[i, f_h] = h[i]
        m = 0  # insertion sort of the n_slots nearest, ties by index
        for q in range(start[i], start[i + 1]):
            j, dj = nbr[q], nd[q]
            if m == n_slots and (dj > best_d[m - 1] or (dj == best_d[m - 1] and j > best[m - 1])):
                continue
            pos_ins = m if m < n_slots else n_slots - 1
            while pos_ins > 0 and (best_d[pos_ins - 1] > dj or (best_d[pos_ins - 1] == dj and best[pos_ins - 1] > j)):
                if pos_ins < n_slots:
                    best[pos_ins] = best[pos_ins - 1]
                    best_d[pos_ins] = best_d[pos_ins - 1]
                    best_e[pos_ins] = best_e[pos_ins - 1]
                pos_ins -= 1
            best[pos_ins] = j
            best_d[pos_ins] = dj
            best_e[pos_ins] = ne[q] if per_edge else 0
            if m < n_slots:
                m += 1
        for k in range(m):
            j = best[k]
            base = own + k * slot
            rx, ry = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1]
            obs[i, base + f_rel] = c * rx + s * ry
            obs[i, base + f_rel + 1] = c * ry - s * rx
            if per_edge:  # seen from ej[e] the angle is negated: 0.0 - sin keeps sin(+0) = +0 (theta is never -0)
                e = best_e[k]
                sin_ij = edge_sin[e] if e >= 0 else 0.0 - edge_sin[-e - 1]
                cos_ij = edge_cos[e] if e >= 0 else edge_cos[-e - 1]
            else:
                dth = theta[j] - theta[i]
                sin_ij, cos_ij = math.sin(dth), math.cos(dth)
            obs[i, base + f_sin] = sin_ij
            obs[i, base + f_cos] = cos_ij
            obs[i, base + f_dist] = best_d[k]
            obs[i, base + f_half] = h[j]
            obs[i, base + f_present] = 1.0
    return total


@njit(cache=True, error_model="numpy")
def world_commands(act, state, cols, max_speed, max_turn_rate, write):
    """Clip body-frame actions (N, 3) into the world velocities of ``write`` (2N, 3); False if any is not finite.

    Rows 0..N-1 of ``write`` get the bars' current velocities (state columns vx, vy, omega
    of ``cols``, ``columns.KERNEL_COLUMNS``; written back unchanged), rows N..2N-1 the
    control bodies' commanded ones.
    """
    c_angle, c_vx, c_vy, c_omega = cols[2], cols[3], cols[4], cols[5]
    n = len(act)
    for i in range(n):
        for c in range(3):
            if not math.isfinite(act[i, c]):
                return False
    for i in range(n):
        f = min(max(act[i, 0], -1.0), 1.0) * max_speed
        s = min(max(act[i, 1], -1.0), 1.0) * max_speed
        w = min(max(act[i, 2], -1.0), 1.0) * max_turn_rate
        c, si = math.cos(state[i, c_angle]), math.sin(state[i, c_angle])
        write[i, 0], write[i, 1], write[i, 2] = state[i, c_vx], state[i, c_vy], state[i, c_omega]
        write[n + i, 0] = c * f - si * s
        write[n + i, 1] = si * f + c * s
        write[n + i, 2] = w
    return True


@njit(cache=True, error_model="numpy")
def clipped(act, low, high):
    """True if every action is finite and one is outside [low, high]: ``actions.warn_out_of_bounds``'s test."""
    outside = False
    for v in act.flat:
        if not math.isfinite(v):
            return False
        if v < low or v > high:
            outside = True
    return outside


@njit(cache=True, error_model="numpy")
def wrap(angle):
    """Scalar geometry.wrap_angle: into (-pi/2, pi/2]."""
    w = (angle + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    return 0.5 * math.pi if w == -0.5 * math.pi else w


#: ``refresh_params``' layout: the int array holds ``columns.KERNEL_COLUMNS`` (6), the slots, the consensus
#: mode's code, then ``ObservationLayout.kernel_fields``; the float array the potential's five constants.
REFRESH_COLUMNS, REFRESH_SLOTS, REFRESH_MODE, REFRESH_FIELDS = 0, 6, 7, 8


def refresh_params(cols, n_slots: int, mode: int, fields, attraction, repulsion, offset, floor, gain):
    """(ints, floats) for ``refresh``: its settings in two arrays, so that a call unboxes two arguments, not ten."""
    ints = np.concatenate((np.asarray(cols, np.int64), [n_slots, mode], np.asarray(fields, np.int64)))
    return ints, np.array((attraction, repulsion, offset, floor, gain), dtype=float)


@njit(cache=True, error_model="numpy")
def _bar_rows(state, ints, theta, ux, uy, pos, vel, frame):
    """Per bar, from the rows of ``state`` (columns ``ints[REFRESH_COLUMNS:]``): the wrapped orientation into
    ``theta``, its unit direction (``ux``, ``uy``), the position (N, 2), the velocity (N, 3) and the frame (2, N):
    the cos and sin of the body angle."""
    c_x, c_y, c_angle = ints[REFRESH_COLUMNS], ints[REFRESH_COLUMNS + 1], ints[REFRESH_COLUMNS + 2]
    c_vx, c_vy, c_omega = ints[REFRESH_COLUMNS + 3], ints[REFRESH_COLUMNS + 4], ints[REFRESH_COLUMNS + 5]
    for i in range(len(state)):
        phi = state[i, c_angle]
        theta[i] = wrap(phi)
        ux[i], uy[i] = math.cos(theta[i]), math.sin(theta[i])
        if theta[i] == phi and phi != 0.0:  # already wrapped: the same cos and sin (not at -0.0, whose sin is -0.0)
            frame[0, i], frame[1, i] = ux[i], uy[i]
        else:
            frame[0, i], frame[1, i] = math.cos(phi), math.sin(phi)
        pos[i, 0], pos[i, 1] = state[i, c_x], state[i, c_y]
        vel[i, 0], vel[i, 1], vel[i, 2] = state[i, c_vx], state[i, c_vy], state[i, c_omega]


@njit(cache=True, error_model="numpy")
def _widest(d):
    """``d.max()`` as numpy gives it (NaN if one is NaN), -inf when empty."""
    widest = -np.inf
    for k in range(len(d)):
        if d[k] > widest or d[k] != d[k]:  # once NaN, nothing compares greater: NaN stays, as in max()
            widest = d[k]
    return widest


@njit(cache=True, error_model="numpy")
def refresh(state, h, ei, ej, ints, floats, theta, d, shares, obs):
    """Fused step for given edges: wrapped theta, edge distances, J shares, observations; returns (J, widest).

    ``ints`` and ``floats`` are ``refresh_params``' (where x, y, angle, vx, vy, omega are in ``state``, the
    slots, the consensus mode, the observation fields; attraction, repulsion, barrier offset and floor,
    consensus gain); ``widest`` is the largest edge distance as ``d.max()`` gives it (NaN if one is NaN),
    -inf without edges.
    """
    n = len(state)
    ux, uy, pos, vel, frame = np.empty(n), np.empty(n), np.empty((n, 2)), np.empty((n, 3)), np.empty((2, n))
    _bar_rows(state, ints, theta, ux, uy, pos, vel, frame)
    edge_distances(pos, ux, uy, h, ei, ej, d)
    return _shares_and_observations_of(pos, frame, theta, vel, h, ei, ej, d, ints, floats, shares, obs), _widest(d)


@njit(cache=True, error_model="numpy")
def _shares_and_observations_of(pos, frame, theta, vel, h, ei, ej, d, ints, floats, shares, obs):
    """``shares_and_observations`` with its settings read from ``refresh_params``' arrays."""
    n_slots, mode, fields = ints[REFRESH_SLOTS], ints[REFRESH_MODE], ints[REFRESH_FIELDS:]
    attraction, repulsion, offset, floor, gain = floats[0], floats[1], floats[2], floats[3], floats[4]
    return shares_and_observations(
        pos, frame, theta, vel, h, ei, ej, d, n_slots, fields, attraction, repulsion, offset, floor, gain, mode, shares,
        obs,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def proximity_refresh(state, h, ints, floats, radius, threshold, ei, ej, edges, theta, d, shares, obs):
    """The proximity graph's step in one call: ``proximity_edges`` into ``ei``, ``ej`` and ``edges`` (their
    distances into ``d[:E]``), ``refresh`` on the E edges found, then ``diameter_bounds`` of the bars at the
    wrapped orientations ``refresh`` wrote (the aggregation record's test, threshold ``threshold``).

    Returns (E, J, widest, bound): ``refresh``'s J and widest, ``diameter_bounds``' 1 / 0 / -1. When the edge
    buffers (and ``d``) are shorter than the candidates E is minus their count and nothing else is computed
    (call again with longer buffers), as in ``proximity_edges``; ``d`` at least as long as ``ei``. One call
    instead of three (numba unboxes every argument of each call), and the bars' rows and the kept edges'
    distances computed once for the edges and the refresh (the same values: the same operations).
    """
    if len(d) < len(ei):  # refresh would write past d's end
        raise ValueError("proximity_refresh: d must be at least as long as the edge buffers")
    n = len(state)
    ux, uy, pos, vel, frame = np.empty(n), np.empty(n), np.empty((n, 2)), np.empty((n, 3)), np.empty((2, n))
    _bar_rows(state, ints, theta, ux, uy, pos, vel, frame)
    m = _edges_within(pos, ux, uy, h, radius, ei, ej, edges, d)
    if m < 0:
        return m, 0.0, 0.0, -1
    total = _shares_and_observations_of(pos, frame, theta, vel, h, ei[:m], ej[:m], d[:m], ints, floats, shares, obs)
    return m, total, _widest(d[:m]), diameter_bounds(pos, theta, h, threshold)


@njit(cache=True, error_model="numpy")
def first_clear(cand, placed, h_new, h_placed, gap):
    """Compiled ``scenarios.first_clear_numpy``: first candidate pose clear of every placed bar, or -1."""
    for c in range(len(cand)):
        ux, uy = math.cos(cand[c, 2]), math.sin(cand[c, 2])
        clear = True
        for j in range(len(placed)):
            vx, vy = math.cos(placed[j, 2]), math.sin(placed[j, 2])
            d = closest(cand[c, 0], cand[c, 1], ux, uy, h_new, placed[j, 0], placed[j, 1], vx, vy, h_placed[j])[0]
            if not d >= gap:
                clear = False
                break
        if clear:
            return c
    return -1


@njit(cache=True, error_model="numpy")
def diameter_bounds(pos, theta, h, threshold):
    """Compiled bound tests of ``metrics.diameter_exceeds`` (graph not complete): 1 if the largest segment
    distance between two bars exceeds ``threshold``, 0 if it does not, -1 if only the all-pairs maximum can tell."""
    n = len(pos)
    mx, my = 0.0, 0.0
    for i in range(n):
        mx += pos[i, 0]
        my += pos[i, 1]
    mx, my = mx / n, my / n
    k, r2 = 0, -1.0
    for i in range(n):
        ox, oy = pos[i, 0] - mx, pos[i, 1] - my
        if ox * ox + oy * oy > r2:
            k, r2 = i, ox * ox + oy * oy
    if 4.0 * r2 <= threshold * threshold:  # every d_ij <= |p_i - p_j| <= 2 max |p - centroid|
        return 0
    for j in range(n):  # d_kj >= |p_k - p_j| - h_k - h_j
        dx, dy = pos[j, 0] - pos[k, 0], pos[j, 1] - pos[k, 1]
        if math.sqrt(dx * dx + dy * dy) - h[j] - h[k] > threshold:
            return 1
    ux, uy = math.cos(theta[k]), math.sin(theta[k])
    for j in range(n):  # the farthest bar's exact distances
        vx, vy = math.cos(theta[j]), math.sin(theta[j])
        if closest(pos[k, 0], pos[k, 1], ux, uy, h[k], pos[j, 0], pos[j, 1], vx, vy, h[j])[0] > threshold:
            return 1
    return -1
