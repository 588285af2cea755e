"""Closest points between an agent's own (possibly displaced) bar and each of its neighbour slots.

The expert evaluates the segment distance to every observed neighbour once for
the law and once per step-size candidate. With every neighbour of a large swarm
observed (N = 100 bars, 99 slots) that is most of its cost, so when numba is
installed (and the env's backend is numba) the pairs go through the env's compiled scalar
``kernels.closest`` (one fused loop, no temporaries); otherwise ``geometry.segment_closest`` in
vectorised numpy computes the same (``tests/baselines/test_expert_scaling.py`` checks that they agree).
"""

from __future__ import annotations

import math

import numpy as np

from barswarm_env import kernels
from barswarm_env.geometry import segment_closest, unit
from barswarm_env.snapshot import backend_name

#: Columns of a displacement (x, y, rotation) in the agent's frame.
DX, DY, DROT = 0, 1, 2


@kernels.njit(cache=True, error_model="numpy")
def _closest_to_slots(disp, rel, u_j, h_i, h_j, out):
    """out[n, t, k] = ``kernels.closest``'s (d, t, u, wx, wy) of own bar n displaced by disp[n, t] against slot k.

    ``disp`` columns are (x, y, rotation); ``rel`` and ``u_j`` columns (x, y).
    """
    for n in range(disp.shape[0]):
        for c in range(disp.shape[1]):
            px, py, th = disp[n, c, DX], disp[n, c, DY], disp[n, c, DROT]
            ux, uy = math.cos(th), math.sin(th)
            for k in range(rel.shape[1]):
                res = kernels.closest(
                    px, py, ux, uy, h_i[n], rel[n, k, 0], rel[n, k, 1], u_j[n, k, 0], u_j[n, k, 1], h_j[n, k]
                )
                for f in range(kernels.CLOSEST_SIZE):
                    out[n, c, k, f] = res[f]


def closest_to_slots(displacement, rel, u_j, h_i, h_j, compiled: bool | None = None):
    """``(d, t, u, w)`` for the own bar (midpoint 0, direction (1, 0) before ``displacement``) and every slot.

    ``displacement`` is ``[..., T, 3]`` (x, y, rotation) in the agent's frame, ``rel`` and
    ``u_j`` ``[..., K, 2]``, ``h_i`` ``[..., 1]``, ``h_j`` ``[..., K]``; results are ``[..., T, K]``
    (``w`` ``[..., T, K, 2]``). ``compiled`` defaults to the env's backend (``snapshot.backend_name``:
    numba when installed, unless BARSWARM_BACKEND=numpy); ``compiled=False`` forces the numpy reference.
    """
    if compiled is None:
        compiled = backend_name() == "numba"
    displacement = np.asarray(displacement, dtype=float)
    lead, n_t, n_k = rel.shape[:-2], displacement.shape[-2], rel.shape[-2]
    if not compiled:
        p_i = displacement[..., :, None, :2]
        u_i = unit(displacement[..., :, None, 2])
        return segment_closest(
            p_i, u_i, h_i[..., None, :], rel[..., None, :, :], u_j[..., None, :, :], h_j[..., None, :]
        )
    m = int(np.prod(lead, dtype=int))
    out = np.empty((m, n_t, n_k, kernels.CLOSEST_SIZE))
    _closest_to_slots(
        np.ascontiguousarray(np.broadcast_to(displacement, lead + (n_t, 3)).reshape(m, n_t, 3)),  # (x, y, rotation)
        np.ascontiguousarray(rel.reshape(m, n_k, 2), dtype=float),
        np.ascontiguousarray(u_j.reshape(m, n_k, 2), dtype=float),
        np.ascontiguousarray(np.broadcast_to(h_i, lead + (1,)).reshape(m), dtype=float),
        np.ascontiguousarray(np.broadcast_to(h_j, lead + (n_k,)).reshape(m, n_k), dtype=float),
        out,
    )
    out = out.reshape(lead + (n_t, n_k, kernels.CLOSEST_SIZE))
    k = kernels
    return out[..., k.CLOSEST_D], out[..., k.CLOSEST_T], out[..., k.CLOSEST_U], out[..., k.CLOSEST_W]
