"""The orchard expert's guards in one compiled call each for all bars (numba).

``formation_guarded`` is ``formation_guard.formation_credit`` followed by ``formation_guard.formation_guard``
(the formation-aware neighbour guard in transit), ``trunk_guard_scale`` is
``OrchardExpertPolicy.trunk_guard``: the numpy versions' formulas in their order of operations, per
bar and slot, without the dozens of small array operations (``tests/baselines/test_guard_kernel.py`` compares them).
"""

from __future__ import annotations

import numpy as np

from barswarm_env import kernels


@kernels.njit(cache=True, error_model="numpy")
def formation_guarded(velocity, common, d, rate, params, out):
    """Fill ``out`` (N, 3) with the formation-guarded velocity (before the final saturation).

    ``velocity``, ``common`` (N, 3); ``d`` (N, K) distances (inf in empty slots); ``rate`` (N, K, 3);
    ``params``: (bar radius, horizon, guard fraction, credit share, credit margin).
    """
    radius, horizon, fraction, share, margin = params[0], params[1], params[2], params[3], params[4]
    k_slots = d.shape[1]
    allowed = np.empty(k_slots)
    c_drift = np.empty(k_slots)
    c_rest = np.empty(k_slots)
    for n in range(velocity.shape[0]):
        dx, dy, dw = common[n, 0], common[n, 1], common[n, 2]
        rx, ry, rw = velocity[n, 0] - dx, velocity[n, 1] - dy, velocity[n, 2] - dw
        alpha = 1.0
        for k in range(k_slots):
            r0, r1, r2 = rate[n, k, 0], rate[n, k, 1], rate[n, k, 2]
            clearance = d[n, k] - 2.0 * radius
            credit = 0.0
            if np.isfinite(clearance):  # ``formation_credit``
                closing = max(-(r0 * dx + r1 * dy), 0.0)
                taper = min(max((clearance - margin) / margin, 0.0), 1.0)
                credit = share * taper * closing
            allowed[k] = fraction * 0.5 * max(d[n, k] - 2.0 * radius, 0.0) / horizon + credit
            c_drift[k] = -(r0 * dx + r1 * dy + r2 * dw)
            c_rest[k] = -(r0 * rx + r1 * ry + r2 * rw)
            if c_drift[k] > allowed[k]:
                alpha = min(alpha, allowed[k] / c_drift[k])
        alpha = min(max(alpha, 0.0), 1.0)
        rest = 1.0
        for k in range(k_slots):
            left = max(allowed[k] - alpha * max(c_drift[k], 0.0), 0.0)
            left = left + max(-alpha * c_drift[k], 0.0)
            if c_rest[k] > left:
                rest = min(rest, left / c_rest[k])
        rest = min(max(rest, 0.0), 1.0)
        out[n, 0] = alpha * dx + rest * rx
        out[n, 1] = alpha * dy + rest * ry
        out[n, 2] = alpha * dw + rest * rw


@kernels.njit(cache=True, error_model="numpy")
def trunk_guard_scale(velocity, g, rate, fraction, horizon, out):
    """Fill ``out`` (N,) with the factor in (0, 1] keeping every trunk clearance ``g`` (N, M) from shrinking by
    more than ``fraction`` of itself over ``horizon``; ``rate`` (N, M, 3) the clearances' gradients."""
    for n in range(velocity.shape[0]):
        factor = 1.0
        for m in range(g.shape[1]):
            vx, vy, vw = velocity[n, 0], velocity[n, 1], velocity[n, 2]
            closing = -(rate[n, m, 0] * vx + rate[n, m, 1] * vy + rate[n, m, 2] * vw)
            allowed = fraction * max(g[n, m], 0.0) / horizon
            if closing > allowed:
                factor = min(factor, allowed / closing)
        out[n] = factor
