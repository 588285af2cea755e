"""The unicycle expert's conversion (``baselines.unicycle.unicycle_actions``) in one compiled call for all bars.

The numpy version runs some forty small array operations per call; at the paper's ten bars they cost
about ten times the bar law itself (``baselines.law_kernel``). ``robot_actions`` does the same per
bar in one loop: endpoint velocities (eq. 7), the capped feed-forward plus the endpoint-error
feedback (eq. 29), the held I/O linearisation at the midpoint heading with numpy's ``sinc``
written out, and the common scaling to the robots' limits, with numpy's operations in numpy's
order. The headings come from the C library's ``atan2`` where numpy may use its own vectorised
one, so results agree to the last few bits, not always to the last one (``tests/baselines/test_unicycle_kernel.py``).
"""

from __future__ import annotations

import math

import numpy as np

from barswarm_env import kernels

#: ``params`` of ``robot_actions``, in order.
K1, K2, CAP, CONTROL_OFFSET, DT, MAX_SPEED, MAX_TURN = range(7)
#: What numpy's ``sinc`` puts for a zero argument (``np.finfo(float).eps``).
EPS = float(np.finfo(float).eps)


@kernels.njit(cache=True, error_model="numpy")
def _held(px, py, heading, g, dt, iterations):
    """``unicycle.held_io_linearisation`` of one robot: (q, w)."""
    c, s = math.cos(heading), math.sin(heading)
    q = c * px + s * py
    w = (-s * px + c * py) / g
    for _ in range(iterations):
        half = 0.5 * w * dt
        c, s = math.cos(heading + half), math.sin(heading + half)
        q = c * px + s * py
        w = (-s * px + c * py) / g
        y = np.pi * (half / np.pi)  # numpy's sinc(half / pi): sin(y) / y, with y = eps at 0
        y = y if y != 0 else EPS
        shrink = math.sin(y) / y
        q, w = q / shrink, w / shrink
    return q, w


@kernels.njit(cache=True, error_model="numpy")
def robot_actions(velocity, h, offset, heading_sc, params, iterations, out):
    """Fill ``out`` (N, 4) with (q_A, w_A, q_B, w_B) normalised, as ``unicycle.unicycle_actions``.

    ``velocity`` (N, 3) body-frame bar velocities; ``h`` (N,) half lengths; ``offset`` and ``heading_sc``
    (N, 2, 2) the robots' tracking offsets and (sin, cos) headings as observed; ``params``: k1, k2, the
    feed-forward cap (speed share times robot_max_speed), control offset, dt, robot_max_speed,
    robot_max_turn_rate (``K1`` ...).
    """
    k1, k2, cap, g, dt = params[K1], params[K2], params[CAP], params[CONTROL_OFFSET], params[DT]
    q = np.empty(2)
    w = np.empty(2)
    ex = np.empty(2)
    ey = np.empty(2)
    for n in range(velocity.shape[0]):
        vx, vy, spin = velocity[n, 0], velocity[n, 1], h[n] * velocity[n, 2]
        ex[0], ey[0] = k1 * vx, k1 * (vy + -1.0 * spin)  # end A moves at v - h omega u_perp
        ex[1], ey[1] = k1 * vx, k1 * (vy + 1.0 * spin)  # end B at v + h omega u_perp
        peak = max(math.sqrt(ex[0] * ex[0] + ey[0] * ey[0]), math.sqrt(ex[1] * ex[1] + ey[1] * ey[1]))
        shrink = max(1.0, peak / cap)
        for r in range(2):
            px = ex[r] / shrink - k2 * offset[n, r, 0]
            py = ey[r] / shrink - k2 * offset[n, r, 1]
            heading = math.atan2(heading_sc[n, r, 0], heading_sc[n, r, 1])
            qr, wr = _held(px, py, heading, g, dt, iterations)
            q[r], w[r] = qr / params[MAX_SPEED], wr / params[MAX_TURN]
        excess = max(max(abs(q[0]), abs(q[1])), max(abs(w[0]), abs(w[1])))
        scale = 1.0 / max(1.0, excess)
        out[n, 0], out[n, 1], out[n, 2], out[n, 3] = q[0] * scale, w[0] * scale, q[1] * scale, w[1] * scale
