"""The safety filter's whole twist step in one compiled loop over bars (numba).

``SafetyFilter.filter_twist`` in numpy (``barrier``, ``qp``) runs a few dozen array operations
per call whatever N is; at 10 bars their fixed cost made the filter cost several env steps.
``filter_twists`` computes the same for every bar in one loop: each bar reads its own
observation row only (decentralised; the number of slots that can bind is the one quantity
shared by all bars, as in numpy), builds its endpoint-candidate and trunk conditions
(``barrier.neighbour_barriers``, ``trunk_barriers``) with the env's scalar ``kernels.closest``,
turns them into linear constraints at the actuator's lag (``linear_constraints``), keeps a
proposal that satisfies them, else solves the minimal-change QP on the ``qp_constraints``
nearest to binding plus the box (``qp.min_change``: active sets of size 1, 2, 3 in turn, the
cheapest feasible KKT point), checks every condition, and re-solves once at the lag of the
first solution, with the same formulas as the numpy reference (``tests/baselines/safety/test_safety_kernel.py``
checks both against recorded actions). Without numba ``kernels.njit`` leaves it plain Python
(correct, slow); the filter then uses numpy.
"""

from __future__ import annotations

import math

import numpy as np

from barswarm_env import kernels

from .qp import SINGULAR

#: Positions in ``ObservationLayout.kernel_fields`` (own velocity, own half length, own size, slot
#: size, then the slot's rel_position, sin, cos, distance, half_length, present).
F_VEL, F_HALF, F_OWN, F_SLOT, F_REL, F_SIN, F_COS, F_DIST, F_HALF_J, F_PRESENT = range(10)
#: Positions in ``trunk_fields`` (block start, observed trunks, slot size, rel_position, radius, present).
T_START, T_COUNT, T_SIZE, T_REL, T_RADIUS, T_PRESENT = range(6)
#: Positions in ``params`` (dt, contact_radius, margin, rate, qp_constraints, tolerance).
P_DT, P_RADIUS, P_MARGIN, P_RATE, P_QP, P_TOL = range(6)
#: Columns of ``filter_twists``' output: the filtered normalised twist, intervened, fallback, |change|.
OUT_TWIST, OUT_INTERVENED, OUT_FALLBACK, OUT_CHANGE, OUT_SIZE = slice(0, 3), 3, 4, 5, 6
#: Box rows of the QP (a_c >= -1 and -a_c >= -1 for c = 0, 1, 2).
BOX_ROWS = 6


@kernels.njit(cache=True, error_model="numpy")
def _lag(speed, acc, dt):
    """``barrier.Actuator.lag`` for one axis group: motion lost ramping by ``speed`` at ``acc``."""
    tau = speed / acc
    if tau <= dt:
        return 0.5 * tau
    return dt - acc * dt * dt / (2.0 * (speed if speed > 0 else 1.0))


@kernels.njit(cache=True, error_model="numpy")
def _constraints(grad, hs, present, n_c, x, v_prev, scale, lin_acc, ang_acc, dt, curvature, g, b):
    """``barrier.linear_constraints`` of one bar at the lag of commanded normalised twist ``x``."""
    dv0 = x[0] * scale[0] - v_prev[0]
    dv1 = x[1] * scale[1] - v_prev[1]
    dv2 = x[2] * scale[2] - v_prev[2]
    c_lin = _lag(math.hypot(dv0, dv1), lin_acc, dt)
    c_ang = _lag(abs(dv2), ang_acc, dt)
    f0, f1, f2 = (dt - c_lin) * scale[0], (dt - c_lin) * scale[1], (dt - c_ang) * scale[2]
    e0, e1, e2 = c_lin * v_prev[0], c_lin * v_prev[1], c_ang * v_prev[2]
    for c in range(n_c):
        if present[c]:
            g[c, 0], g[c, 1], g[c, 2] = grad[c, 0] * f0, grad[c, 1] * f1, grad[c, 2] * f2
            b[c] = hs[c] + curvature - (grad[c, 0] * e0 + grad[c, 1] * e1 + grad[c, 2] * e2)
        else:
            g[c, 0], g[c, 1], g[c, 2] = 0.0, 0.0, 0.0
            b[c] = -1.0


@kernels.njit(cache=True, error_model="numpy")
def _holds(g, b, n_c, x, tol):
    """Every one of the first ``n_c`` constraints G x >= b holds at ``x`` (``tol`` times max(1, |g_c|))."""
    for c in range(n_c):
        slack = g[c, 0] * x[0] + g[c, 1] * x[1] + g[c, 2] * x[2] - b[c]
        norm = math.sqrt(g[c, 0] * g[c, 0] + g[c, 1] * g[c, 1] + g[c, 2] * g[c, 2])
        if not slack >= -tol * max(1.0, norm):
            return False
    return True


@kernels.njit(cache=True, error_model="numpy")
def _min_change(x0, gq, bq, n_q, tol, x):
    """``qp.min_change`` for one problem of ``n_q`` constraints: fills ``x``, returns feasible."""
    tq = np.empty(n_q)
    for q in range(n_q):
        tq[q] = tol * max(1.0, math.sqrt(gq[q, 0] * gq[q, 0] + gq[q, 1] * gq[q, 1] + gq[q, 2] * gq[q, 2]))
    x[0], x[1], x[2] = x0[0], x0[1], x0[2]
    if _feasible(gq, bq, n_q, tq, x0[0], x0[1], x0[2]):
        return True
    best = np.inf
    # one active constraint: the projection onto its plane
    for i in range(n_q):
        gg = gq[i, 0] * gq[i, 0] + gq[i, 1] * gq[i, 1] + gq[i, 2] * gq[i, 2]
        if not gg > 0:
            continue
        lam = (bq[i] - (gq[i, 0] * x0[0] + gq[i, 1] * x0[1] + gq[i, 2] * x0[2])) / gg
        p0, p1, p2 = x0[0] + lam * gq[i, 0], x0[1] + lam * gq[i, 1], x0[2] + lam * gq[i, 2]
        if lam >= -tol and _feasible(gq, bq, n_q, tq, p0, p1, p2):
            cost = (p0 - x0[0]) ** 2 + (p1 - x0[1]) ** 2 + (p2 - x0[2]) ** 2
            if cost < best:
                best, x[0], x[1], x[2] = cost, p0, p1, p2
    if best < np.inf:
        return True
    # two: the projection onto their line
    for i in range(n_q):
        for j in range(i + 1, n_q):
            a = gq[i, 0] * gq[i, 0] + gq[i, 1] * gq[i, 1] + gq[i, 2] * gq[i, 2]
            c = gq[i, 0] * gq[j, 0] + gq[i, 1] * gq[j, 1] + gq[i, 2] * gq[j, 2]
            d = gq[j, 0] * gq[j, 0] + gq[j, 1] * gq[j, 1] + gq[j, 2] * gq[j, 2]
            det = a * d - c * c
            if not det > SINGULAR * a * d:
                continue
            r1 = bq[i] - (gq[i, 0] * x0[0] + gq[i, 1] * x0[1] + gq[i, 2] * x0[2])
            r2 = bq[j] - (gq[j, 0] * x0[0] + gq[j, 1] * x0[1] + gq[j, 2] * x0[2])
            l1, l2 = (d * r1 - c * r2) / det, (a * r2 - c * r1) / det
            p0 = x0[0] + l1 * gq[i, 0] + l2 * gq[j, 0]
            p1 = x0[1] + l1 * gq[i, 1] + l2 * gq[j, 1]
            p2 = x0[2] + l1 * gq[i, 2] + l2 * gq[j, 2]
            if l1 >= -tol and l2 >= -tol and _feasible(gq, bq, n_q, tq, p0, p1, p2):
                cost = (p0 - x0[0]) ** 2 + (p1 - x0[1]) ** 2 + (p2 - x0[2]) ** 2
                if cost < best:
                    best, x[0], x[1], x[2] = cost, p0, p1, p2
    if best < np.inf:
        return True
    # three: the point where their planes meet (Cramer's rule with cross products)
    for i in range(n_q):
        for j in range(i + 1, n_q):
            for k in range(j + 1, n_q):
                # c23 = g_j x g_k, c31 = g_k x g_i, c12 = g_i x g_j
                a0 = gq[j, 1] * gq[k, 2] - gq[j, 2] * gq[k, 1]
                a1 = gq[j, 2] * gq[k, 0] - gq[j, 0] * gq[k, 2]
                a2 = gq[j, 0] * gq[k, 1] - gq[j, 1] * gq[k, 0]
                det = gq[i, 0] * a0 + gq[i, 1] * a1 + gq[i, 2] * a2
                scale = (
                    (gq[i, 0] * gq[i, 0] + gq[i, 1] * gq[i, 1] + gq[i, 2] * gq[i, 2])
                    * (gq[j, 0] * gq[j, 0] + gq[j, 1] * gq[j, 1] + gq[j, 2] * gq[j, 2])
                    * (gq[k, 0] * gq[k, 0] + gq[k, 1] * gq[k, 1] + gq[k, 2] * gq[k, 2])
                )
                if not det * det > SINGULAR * scale:
                    continue
                b0 = gq[k, 1] * gq[i, 2] - gq[k, 2] * gq[i, 1]
                b1 = gq[k, 2] * gq[i, 0] - gq[k, 0] * gq[i, 2]
                b2 = gq[k, 0] * gq[i, 1] - gq[k, 1] * gq[i, 0]
                c0 = gq[i, 1] * gq[j, 2] - gq[i, 2] * gq[j, 1]
                c1 = gq[i, 2] * gq[j, 0] - gq[i, 0] * gq[j, 2]
                c2 = gq[i, 0] * gq[j, 1] - gq[i, 1] * gq[j, 0]
                p0 = (bq[i] * a0 + bq[j] * b0 + bq[k] * c0) / det
                p1 = (bq[i] * a1 + bq[j] * b1 + bq[k] * c1) / det
                p2 = (bq[i] * a2 + bq[j] * b2 + bq[k] * c2) / det
                s0, s1, s2 = p0 - x0[0], p1 - x0[1], p2 - x0[2]
                l1 = (a0 * s0 + a1 * s1 + a2 * s2) / det
                l2 = (b0 * s0 + b1 * s1 + b2 * s2) / det
                l3 = (c0 * s0 + c1 * s1 + c2 * s2) / det
                if l1 >= -tol and l2 >= -tol and l3 >= -tol and _feasible(gq, bq, n_q, tq, p0, p1, p2):
                    cost = s0 * s0 + s1 * s1 + s2 * s2
                    if cost < best:
                        best, x[0], x[1], x[2] = cost, p0, p1, p2
    if best < np.inf:
        return True
    x[0], x[1], x[2] = x0[0], x0[1], x0[2]
    return False


@kernels.njit(cache=True, error_model="numpy")
def _feasible(gq, bq, n_q, tq, p0, p1, p2):
    for q in range(n_q):
        if not gq[q, 0] * p0 + gq[q, 1] * p1 + gq[q, 2] * p2 - bq[q] >= -tq[q]:
            return False
    return True


@kernels.njit(cache=True, error_model="numpy")
def _solve(x0, g, b, n_c, m, tol, gq, bq, distance, x):
    """``SafetyFilter._solve`` for one bar: the proposal if it holds, else the QP on the ``m`` nearest."""
    if _holds(g, b, n_c, x0, tol):
        x[0], x[1], x[2] = x0[0], x0[1], x0[2]
        return True
    for c in range(n_c):
        norm = math.sqrt(g[c, 0] * g[c, 0] + g[c, 1] * g[c, 1] + g[c, 2] * g[c, 2])
        slack = g[c, 0] * x0[0] + g[c, 1] * x0[1] + g[c, 2] * x0[2] - b[c]
        distance[c] = slack / norm if norm > 0 else (np.inf if slack >= 0 else -np.inf)
    m = min(m, n_c)
    for q in range(m):  # the m constraints nearest to binding (selection; their order does not matter)
        best = q
        for c in range(q + 1, n_c):
            if distance[c] < distance[best]:
                best = c
        if best != q:
            distance[q], distance[best] = distance[best], distance[q]
            for col in range(3):
                g[q, col], g[best, col] = g[best, col], g[q, col]
            b[q], b[best] = b[best], b[q]
        gq[q, 0], gq[q, 1], gq[q, 2], bq[q] = g[q, 0], g[q, 1], g[q, 2], b[q]
    for axis in range(3):
        for sign in range(2):
            row = m + 2 * axis + sign
            gq[row, 0], gq[row, 1], gq[row, 2] = 0.0, 0.0, 0.0
            gq[row, axis] = 1.0 if sign == 0 else -1.0
            bq[row] = -1.0
    feasible = _min_change(x0, gq, bq, m + BOX_ROWS, tol, x)
    return feasible and _holds(g, b, n_c, x, tol)


@kernels.njit(cache=True, error_model="numpy")
def filter_twists(obs, fields, n_slots, trunk_fields, proposed, scale, lin_acc, ang_acc, curvature, params, out):
    """Filtered normalised twists of every bar into ``out`` (N, ``OUT_SIZE``): see ``OUT_*``.

    ``obs`` (N, size) float64; ``fields``: ``ObservationLayout.kernel_fields``; ``trunk_fields``: see
    ``T_*`` (count 0 without trunks); ``proposed`` (N, 3) normalised twists; ``scale`` (N, 3); ``lin_acc``,
    ``ang_acc``, ``curvature`` (N,) (``SafetyFilter``'s actuator and e_i); ``params``: see ``P_*``.
    """
    dt, radius, margin, rate = params[P_DT], params[P_RADIUS], params[P_MARGIN], params[P_RATE]
    m, tol = int(params[P_QP]), params[P_TOL]
    f_vel, f_half, own, slot = fields[F_VEL], fields[F_HALF], fields[F_OWN], fields[F_SLOT]
    f_rel, f_sin, f_cos, f_dist = fields[F_REL], fields[F_SIN], fields[F_COS], fields[F_DIST]
    f_half_j, f_present = fields[F_HALF_J], fields[F_PRESENT]
    n = obs.shape[0]
    # ---- the slots that can bind any bar (``SafetyFilter.relevant_slots``), shared by all bars
    k_slots = 1
    for i in range(n):
        v0, v1, v2 = obs[i, f_vel], obs[i, f_vel + 1], obs[i, f_vel + 2]
        speed = max(math.hypot(scale[i, 0], scale[i, 1]), math.hypot(v0, v1))
        turn = max(scale[i, 2], abs(v2))
        reach = dt * (speed + obs[i, f_half] * turn)
        for k in range(n_slots - 1, k_slots - 1, -1):
            base = own + k * slot
            h = obs[i, base + f_dist] - 2.0 * radius - margin
            if obs[i, base + f_present] > 0.5 and 0.5 * rate * h - curvature[i] <= reach:
                k_slots = k + 1
                break
    n_t = trunk_fields[T_COUNT]
    n_c = 4 * k_slots + n_t
    grad, hs, present = np.empty((n_c, 3)), np.empty(n_c), np.empty(n_c, np.bool_)
    g, b, distance = np.empty((n_c, 3)), np.empty(n_c), np.empty(n_c)
    gq, bq = np.empty((m + BOX_ROWS, 3)), np.empty(m + BOX_ROWS)
    x0, x, v_prev = np.empty(3), np.empty(3), np.empty(3)
    for i in range(n):
        h_i = obs[i, f_half]
        for col in range(3):
            v_prev[col] = obs[i, f_vel + col]
            x0[col] = min(max(proposed[i, col], -1.0), 1.0)
        # ---- the neighbours' conditions (``barrier.neighbour_barriers``): four endpoint candidates each
        for k in range(k_slots):
            base = own + k * slot
            sin, cos = obs[i, base + f_sin], obs[i, base + f_cos]
            on = obs[i, base + f_present] > 0.5
            if on:
                norm = math.hypot(cos, sin)
                rx, ry = obs[i, base + f_rel], obs[i, base + f_rel + 1]
                ux, uy, h_j = cos / norm, sin / norm, obs[i, base + f_half_j]
            else:
                rx, ry, ux, uy, h_j = 0.0, 2.0 * (1.0 + h_i), 1.0, 0.0, 1.0
            d = kernels.closest(0.0, 0.0, 1.0, 0.0, h_i, rx, ry, ux, uy, h_j)[0]
            h = d - 2.0 * radius - margin
            for e in range(4):
                s = -1.0 if e % 2 == 0 else 1.0
                if e < 2:  # own end (s h_i, 0) against the neighbour's segment
                    ex = s * h_i
                    along = min(max((ex - rx) * ux + (0.0 - ry) * uy, -h_j), h_j)
                    wx, wy, lever = ex - (rx + along * ux), 0.0 - (ry + along * uy), s * h_i
                else:  # the neighbour's end against the own segment
                    fx, fy = rx + s * h_j * ux, ry + s * h_j * uy
                    lever = min(max(fx, -h_i), h_i)
                    wx, wy = lever - fx, 0.0 - fy
                d_c = math.hypot(wx, wy)
                inv = d_c if d_c > 0 else 1.0
                c = 4 * k + e
                grad[c, 0], grad[c, 1], grad[c, 2] = wx / inv, wy / inv, lever * (wy / inv)
                present[c] = on
                hs[c] = -0.5 * ((d_c - 2.0 * radius - margin) - (1.0 - rate) * h)
        # ---- the trunks' conditions (``barrier.trunk_barriers``): share 1
        for t in range(n_t):
            base = trunk_fields[T_START] + t * trunk_fields[T_SIZE]
            c = 4 * k_slots + t
            on = obs[i, base + trunk_fields[T_PRESENT]] > 0.5
            cx, cy = obs[i, base + trunk_fields[T_REL]], obs[i, base + trunk_fields[T_REL] + 1]
            along = min(max(cx, -h_i), h_i)
            ax, ay = along - cx, 0.0 - cy
            gap = math.hypot(ax, ay)
            nx, ny = (ax / gap, ay / gap) if gap > 0.0 else (0.0, 0.0)
            grad[c, 0], grad[c, 1], grad[c, 2] = nx, ny, along * ny
            present[c] = on
            hs[c] = -(rate * ((gap - obs[i, base + trunk_fields[T_RADIUS]]) - radius - margin))
        # ---- solve at the proposal's lag; re-solve once at the first solution's lag if it changed
        _constraints(grad, hs, present, n_c, x0, v_prev, scale[i], lin_acc[i], ang_acc[i], dt, curvature[i], g, b)
        ok = _solve(x0, g, b, n_c, m, tol, gq, bq, distance, x)
        if x[0] != x0[0] or x[1] != x0[1] or x[2] != x0[2]:
            _constraints(grad, hs, present, n_c, x, v_prev, scale[i], lin_acc[i], ang_acc[i], dt, curvature[i], g, b)
            ok = _solve(x0, g, b, n_c, m, tol, gq, bq, distance, x)
        changed, change = False, 0.0
        for col in range(3):
            out[i, col] = min(max(x[col], -1.0), 1.0) if ok else 0.0
            changed = changed or out[i, col] != x0[col]
            change += (out[i, col] - x0[col]) ** 2
        out[i, OUT_INTERVENED] = 1.0 if changed else 0.0
        out[i, OUT_FALLBACK] = 0.0 if ok else 1.0
        out[i, OUT_CHANGE] = math.sqrt(change)
