"""Compiled (numba) trunk sensing for the orchard's step: slots, observation block and barrier in one loop.

``trunk_slots`` computes what ``trunk_sensing.nearest_trunks`` (the M nearest trunks within
``radius`` of each bar's segment, ties by trunk id), the orchard's observation block
(``scenarios.orchard.TRUNK`` fields in the agent's frame), the trunk barrier sum
(``orchard_potential.trunk_barrier``) and the nearest trunk's distance compute with numpy, fused per
bar over the 3 x 3 cells of the ``TrunkIndex`` around its midpoint, without temporaries.
``trunk_slots_of_state`` does the same from the world's state rows and also gives the barrier's drop
since the last step (the orchard's reward term). Their settings come in two arrays (``trunk_params``), so
that a call unboxes seven to nine arguments, not seventeen.
``tests/barswarm_env/scenarios/orchard/test_orchard.py`` checks them against the numpy path. Without
numba (``kernels.AVAILABLE`` False) the orchard uses the numpy path.
"""

from __future__ import annotations

import math

import numpy as np

from ...kernels import njit

# Fields of a trunk slot, in scenarios.orchard.TRUNK order.
_REL_X, _REL_Y, _RADIUS, _DIST, _PRESENT = range(5)

#: ``trunk_params``' layout. The int array: the state's x, y and angle columns (``columns.KERNEL_COLUMNS``'
#: first three), then the index's M sorted cell keys, then the M trunk ids in that order. The float array:
#: the cell side, then the trunk radius, sensing radius, contact radius, barrier gain, reach and floor, then
#: the reward's scale of the barrier's drop.
INT_COLUMNS, INT_KEYS = 0, 3
FLOAT_CELL, FLOAT_RHO, FLOAT_RADIUS, FLOAT_CONTACT, FLOAT_GAIN, FLOAT_REACH, FLOAT_FLOOR, FLOAT_SCALE = range(8)


def trunk_params(columns, index, scalars, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(ints, floats) of the kernels: the state's (x, y, angle) ``columns``, the ``TrunkIndex``'s sorted keys
    and order, its cell side, the ``scalars`` (trunk radius, sensing radius, contact radius, barrier gain, reach,
    floor) and the drop's ``scale``."""
    columns = np.asarray(columns, np.int64)[:3]
    ints = np.concatenate((columns, index.sorted_keys.astype(np.int64), index.order.astype(np.int64)))
    return ints, np.array((index.cell, *scalars, scale), dtype=float)


@njit(cache=True, error_model="numpy")
def _slots(pos, angle, h, ints, centres, floats, ids, dist, block, phi):
    """``trunk_slots``' loop (called from the two kernels: no dispatch of its own)."""
    n, m = ids.shape
    n_trunks = (len(ints) - INT_KEYS) // 2
    keys, order = ints[INT_KEYS : INT_KEYS + n_trunks], ints[INT_KEYS + n_trunks :]
    cell, rho, radius = floats[FLOAT_CELL], floats[FLOAT_RHO], floats[FLOAT_RADIUS]
    contact, gain, reach, floor = floats[FLOAT_CONTACT], floats[FLOAT_GAIN], floats[FLOAT_REACH], floats[FLOAT_FLOOR]
    nearest = np.inf
    for i in range(n):
        phi[i] = 0.0
        for k in range(m):
            ids[i, k] = -1
            dist[i, k] = np.inf
        cu, su = math.cos(angle[i]), math.sin(angle[i])
        px, py = pos[i, 0], pos[i, 1]
        cx, cy = np.int64(math.floor(px / cell)), np.int64(math.floor(py / cell))
        for dx in range(-1, 2):
            # the column's three cells (cy - 1 ... cy + 1) have consecutive keys: one range of the sorted keys,
            # visited in the same order as cell by cell
            column = (cx + dx) << 32
            lo = np.searchsorted(keys, column + (cy - 1), side="left")
            hi = np.searchsorted(keys, column + (cy + 1), side="right")
            for q in range(lo, hi):
                t = order[q]
                rx, ry = centres[t, 0] - px, centres[t, 1] - py
                along = min(max(rx * cu + ry * su, -h[i]), h[i])
                ax, ay = px + along * cu - centres[t, 0], py + along * su - centres[t, 1]
                d = math.sqrt(ax * ax + ay * ay) - rho
                if d > radius:
                    continue
                k = m  # insertion sort by (distance, trunk id)
                while k > 0 and (dist[i, k - 1] > d or (dist[i, k - 1] == d and ids[i, k - 1] > t)):
                    k -= 1
                if k >= m:
                    continue
                for j in range(m - 1, k, -1):
                    ids[i, j] = ids[i, j - 1]
                    dist[i, j] = dist[i, j - 1]
                ids[i, k] = t
                dist[i, k] = d
        for k in range(m):
            t = ids[i, k]
            if t < 0:
                for f in range(5):
                    block[i, k, f] = 0.0
                continue
            rx, ry = centres[t, 0] - px, centres[t, 1] - py
            block[i, k, _REL_X] = cu * rx + su * ry
            block[i, k, _REL_Y] = cu * ry - su * rx
            block[i, k, _RADIUS] = rho
            block[i, k, _DIST] = dist[i, k]
            block[i, k, _PRESENT] = 1.0
            g = dist[i, k] - contact
            if g >= reach:
                continue
            gc = max(g, floor)
            value = gain * (1.0 / gc + gc / reach**2 - 2.0 / reach)
            slope = gain * (1.0 / reach**2 - 1.0 / gc**2)
            phi[i] += value + slope * (min(g, floor) - floor)
        if dist[i, 0] < nearest or dist[i, 0] != dist[i, 0]:  # once NaN, nothing compares less: NaN stays
            nearest = dist[i, 0]
    return nearest


@njit(cache=True, error_model="numpy")
def trunk_slots(pos, angle, h, ints, centres, floats, ids, dist, block, phi):
    """Fill ``ids``, ``dist`` (N, M), ``block`` (N, M, 5) and ``phi`` (N,), each bar's trunk barrier; return the
    least first-slot distance, ``dist[:, 0].min()`` (NaN if one is NaN). ``ints``, ``floats``: ``trunk_params``.

    Filling the caller's ``phi``, not returning a new array: numba boxes a returned array at about 1 us.
    """
    return _slots(pos, angle, h, ints, centres, floats, ids, dist, block, phi)


@njit(cache=True, error_model="numpy")
def trunk_slots_of_state(state, h, ints, centres, floats, prev, block, phi, drop):
    """``trunk_slots`` on the bars' rows of the world's ``state`` (midpoint and unwrapped angle in the columns
    of ``ints``) into ``block`` (N, M * 5), the observation's layout of the slots (``trunk_slots``' block
    reshaped), the slots' ids and distances kept inside; also fills ``drop`` (N,) with the barrier's drop
    since the last step, ``(prev - phi) * scale`` as numpy computes it (the floats' scale; 1.0: not multiplied;
    ``prev`` may be ``phi`` itself: a zero drop). Takes the contiguous state, not its column views (numba's call takes
    a strided view several times slower than a contiguous array)."""
    c_x, c_y, c_angle = ints[INT_COLUMNS], ints[INT_COLUMNS + 1], ints[INT_COLUMNS + 2]
    n, m = block.shape[0], block.shape[1] // 5
    pos = np.empty((n, 2))
    angle = np.empty(n)
    for i in range(n):
        pos[i, 0], pos[i, 1], angle[i] = state[i, c_x], state[i, c_y], state[i, c_angle]
    ids, dist = np.empty((n, m), np.int64), np.empty((n, m))
    nearest = _slots(pos, angle, h, ints, centres, floats, ids, dist, block.reshape((n, m, 5)), phi)
    scale = floats[FLOAT_SCALE]
    for i in range(n):
        drop[i] = prev[i] - phi[i]
        if scale != 1.0:
            drop[i] *= scale
    return nearest
