"""The compiled expert's exact-mode floor: the math-library calls that mode makes, alone, on the same observations.

``baselines.law_kernel.law_velocities`` with ``exact=True`` keeps the numpy reference's bits, so it makes the
reference's library calls (its default mode computes the same law without them): per bar
and observed neighbour ``atan2`` (relative orientation), ``hypot`` (the direction's norm), ``hypot``
(the distance), ``sin`` (the consensus torque) and ``cos`` (the consensus potential), and per step
candidate tried ``cos`` and ``hypot`` again. ``library_calls`` makes exactly these calls with one
candidate (the fewest the step-size control tries) and nothing else, so its time bounds the kernel's
from below whatever the arithmetic around it costs.
"""

from __future__ import annotations

import math

from barswarm_env import kernels
from baselines.law_kernel import F_COS, F_OWN, F_PRESENT, F_REL, F_SIN, F_SLOT


@kernels.njit(cache=True, error_model="numpy")
def library_calls(obs, fields, n_slots):
    """The law's library calls on ``obs`` (N, size) float64, one step candidate; returns their sum (kept live)."""
    own, slot = fields[F_OWN], fields[F_SLOT]
    f_rel, f_sin, f_cos, f_present = fields[F_REL], fields[F_SIN], fields[F_COS], fields[F_PRESENT]
    acc = 0.0
    for n in range(obs.shape[0]):
        for k in range(n_slots):
            base = own + k * slot
            if obs[n, base + f_present] > 0.5:
                sin, cos = obs[n, base + f_sin], obs[n, base + f_cos]
                x, y = obs[n, base + f_rel], obs[n, base + f_rel + 1]
                dth = math.atan2(sin, cos)
                acc += math.hypot(cos, sin) + math.hypot(x, y) + math.sin(dth) + math.cos(dth)
                acc += math.cos(dth - 1e-3) + math.hypot(x + 1e-3, y)
    return acc
