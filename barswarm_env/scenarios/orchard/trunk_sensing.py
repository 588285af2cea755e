"""Which static discs (trunks) each bar senses: a grid index built once, queried every step.

Trunks do not move, so their cells are computed once (``TrunkIndex``); a query
joins every bar with the trunks of the 3 x 3 cells around its midpoint's cell,
located by ``searchsorted`` on the sorted cell keys and expanded with ``repeat`` +
``arange`` (no loop over bars or trunks). With cells of side ``reach`` every trunk
whose centre lies within ``reach`` of a midpoint is among the candidates; the cost is
O(N + candidates) at fixed density.

``nearest_trunks`` then keeps, per bar, the ``m`` trunks nearest by the exact
bar-to-disc distance (``disc_distance``) among those within ``radius`` of the bar's
segment, nearest first; slots without a trunk get index -1 and distance inf.
"""

from __future__ import annotations

import numpy as np

from .disc_distance import segment_disc_distance

#: Offsets of the 3 x 3 block of cells around a cell.
_NEIGHBOUR_CELLS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])


class TrunkIndex:
    """Uniform grid of cells of side ``cell`` over static centres (M, 2)."""

    def __init__(self, centres: np.ndarray, cell: float):
        centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        if not np.isfinite(cell) or cell <= 0.0:
            raise ValueError(f"cell={cell!r} is invalid: must be a finite number > 0")
        self.centres, self.cell = centres, float(cell)
        cells = np.floor(centres / self.cell).astype(np.int64)
        keys = self._key(cells)
        self.order = np.argsort(keys, kind="stable")
        self.sorted_keys = keys[self.order]

    @staticmethod
    def _key(cells: np.ndarray) -> np.ndarray:
        # x * 2**32 + y is one-to-one while |y| < 2**31: cells are bounded by the world size over the cell side.
        return (cells[..., 0] << 32) + cells[..., 1]

    def candidates(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point index, trunk index) of every trunk in the 3 x 3 cells around each point (N, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(self.centres) or not len(points):
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        cells = np.floor(points / self.cell).astype(np.int64)
        keys = self._key(cells[:, None, :] + _NEIGHBOUR_CELLS[None]).ravel()  # (N * 9,)
        lo = np.searchsorted(self.sorted_keys, keys, side="left")
        hi = np.searchsorted(self.sorted_keys, keys, side="right")
        counts = hi - lo
        total = int(counts.sum())
        owner = np.repeat(np.arange(len(keys)) // len(_NEIGHBOUR_CELLS), counts)
        starts = np.repeat(lo - np.cumsum(counts) + counts, counts)  # lo of each block, per candidate
        slot = starts + np.arange(total)
        return owner, self.order[slot]


def nearest_trunks(poses, half_lengths, index: TrunkIndex, trunk_radius: float, radius: float, m: int):
    """(ids (N, m) int, distances (N, m)) of the ``m`` nearest trunks within ``radius`` of each bar.

    ``index.cell`` must be at least ``radius + max(half_lengths) + trunk_radius`` so that the
    3 x 3 cells around a midpoint hold every trunk that can be within ``radius`` of its segment.
    """
    poses = np.asarray(poses, dtype=float)
    h = np.asarray(half_lengths, dtype=float)
    n = len(poses)
    reach = radius + float(h.max(initial=0.0)) + trunk_radius
    if index.cell < reach:
        raise ValueError(
            f"index cell {index.cell!r} is smaller than radius + max half length + trunk radius = {reach!r}"
        )
    ids = np.full((n, m), -1, dtype=np.int64)
    dist = np.full((n, m), np.inf)
    bar, trunk = index.candidates(poses[:, :2])
    d = segment_disc_distance(poses[bar], h[bar], index.centres[trunk], trunk_radius)
    keep = d <= radius
    bar, trunk, d = bar[keep], trunk[keep], d[keep]
    order = np.lexsort((trunk, d, bar))  # by bar, then distance, ties by trunk id
    bar, trunk, d = bar[order], trunk[order], d[order]
    first = np.searchsorted(bar, np.arange(n))
    rank = np.arange(len(bar)) - first[bar]
    kept = rank < m
    ids[bar[kept], rank[kept]] = trunk[kept]
    dist[bar[kept], rank[kept]] = d[kept]
    return ids, dist
