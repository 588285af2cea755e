"""Interaction topologies: which bars see each other (the paper's graph G).

Edges are returned as an ``(E, 2)`` int array of pairs ``i < j`` (each
undirected edge once, sorted); ``adjacency`` turns them into the paper's matrix A.

- ``complete``: every pair (the paper's runs).
- ``ring``: i ~ i + 1 (mod N), by agent index.
- ``random``: connected random graph, drawn once per episode from the env's
  seeded generator: a random spanning tree plus every other pair with
  probability ``edge_probability``.
- ``proximity``: pairs whose segment distance is at most ``interaction_radius``,
  recomputed every step (the paper's "time-varying interactions" future work).
  Candidates come from a cell list (``proximity_candidates``), O(N) at fixed density.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the scenarios package imports this module while config loads
    from .config import BarSwarmConfig



def complete_edges(n: int) -> np.ndarray:
    i, j = np.triu_indices(n, k=1)
    return np.stack((i, j), axis=1)


def ring_edges(n: int) -> np.ndarray:
    i = np.arange(n)
    pairs = np.sort(np.stack((i, (i + 1) % n), axis=1), axis=1)
    return np.unique(pairs, axis=0)


def random_connected_edges(n: int, probability: float, rng: np.random.Generator) -> np.ndarray:
    order = rng.permutation(n)
    parents = order[rng.integers(0, np.arange(1, n))]  # attach order[k] to an earlier node
    tree = np.stack((parents, order[1:]), axis=1)
    pairs = complete_edges(n)
    extra = pairs[rng.random(len(pairs)) < probability]
    return np.unique(np.sort(np.concatenate((tree, extra)), axis=1), axis=0)


#: Below this many bars ``proximity_candidates`` tests every pair: fewer numpy calls than the
#: grid, so faster, and the memory (N^2 / 2 pairs) is negligible. Either way the same pairs.
BRUTE_FORCE_MAX_N = 64
#: Grid pairs expanded and tested per block (bounds the temporaries to a few MB). Not a setting.
CANDIDATE_BLOCK = 2**18
#: Cell-neighbour offsets (dx, dy) that meet every pair of distinct adjacent cells once.
_FORWARD_CELLS = ((1, 0), (-1, 1), (0, 1), (1, 1))


def proximity_candidates(midpoints: np.ndarray, half_lengths: np.ndarray, radius: float) -> np.ndarray:
    """Pairs i < j (sorted) whose midpoints lie within ``radius + h_i + h_j``.

    Segment distance >= |p_i - p_j| - h_i - h_j, so these include every pair within
    ``radius``. Same pairs, by the same float test, as ``kernels.grid_candidates``:
    ``|p_i - p_j|^2 <= (radius + h_i + h_j)^2``. Above ``BRUTE_FORCE_MAX_N`` bars a
    uniform grid of cells of side ``radius + 2 max(h)`` is used, so that time and
    memory are O(N) at fixed density (O(N^2) only if all bars crowd into a few cells).
    """
    pos = np.asarray(midpoints, dtype=float)
    h = np.asarray(half_lengths, dtype=float)
    n = len(pos)
    if n <= BRUTE_FORCE_MAX_N:  # triu_indices come in order
        return np.stack(_within(pos, h, radius, *np.triu_indices(n, k=1)), axis=1)
    pieces = [_within(pos, h, radius, i, j) for i, j in _grid_pairs(pos, radius + 2.0 * h.max())]
    i = np.concatenate([p[0] for p in pieces])
    j = np.concatenate([p[1] for p in pieces])
    order = np.argsort(i * n + j, kind="stable")
    return np.stack((i[order], j[order]), axis=1)


def _within(pos, h, radius, i, j):
    """The pairs (i < j) passing the candidate test, in their given order."""
    dx = pos[i, 0] - pos[j, 0]
    dy = pos[i, 1] - pos[j, 1]
    lim = radius + h[i] + h[j]
    keep = dx * dx + dy * dy <= lim * lim
    return i[keep], j[keep]


def _grid_pairs(pos: np.ndarray, reach: float):
    """Yield blocks (i, j), i < j, of every pair of points in the same or adjacent grid cells, each once.

    Cells are those of ``kernels.grid_candidates`` (side ``reach``, from the lower-left
    point). Points are sorted by cell; each point is joined with the points after it in
    its own cell and with every point of the four forward neighbour cells, located by
    ``searchsorted`` and expanded with ``repeat`` + ``arange`` (no loop over points),
    about ``CANDIDATE_BLOCK`` pairs at a time. Cell rows and columns are ranked first,
    so the cell key cannot overflow.
    """
    n = len(pos)
    cell = max(reach, 1e-9)
    cx = ((pos[:, 0] - pos[:, 0].min()) / cell).astype(np.int64)
    cy = ((pos[:, 1] - pos[:, 1].min()) / cell).astype(np.int64)
    cols, col_rank = np.unique(cx, return_inverse=True)
    rows, row_rank = np.unique(cy, return_inverse=True)
    key = row_rank * len(cols) + col_rank
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    cx_s, cy_s = cx[order], cy[order]
    later = np.arange(1, n + 1)
    firsts = [later]  # the later points of the same cell
    counts = [np.searchsorted(sorted_key, sorted_key, side="right") - later]
    for dx, dy in _FORWARD_CELLS:
        col = np.minimum(np.searchsorted(cols, cx_s + dx), len(cols) - 1)
        row = np.minimum(np.searchsorted(rows, cy_s + dy), len(rows) - 1)
        exists = (cols[col] == cx_s + dx) & (rows[row] == cy_s + dy)
        target = np.where(exists, row * len(cols) + col, -1)
        lo = np.searchsorted(sorted_key, target, side="left")
        firsts.append(lo)
        counts.append(np.where(exists, np.searchsorted(sorted_key, target, side="right") - lo, 0))
    first, count = np.concatenate(firsts), np.concatenate(counts)
    owner = np.tile(np.arange(n), len(firsts))
    prefix = np.cumsum(count) - count  # where each (point, cell) run starts in the pair list
    total = int(prefix[-1] + count[-1])
    bounds = np.unique(np.searchsorted(prefix, np.arange(0, total, CANDIDATE_BLOCK), side="left"))
    bounds = np.append(bounds, len(count))
    for e0, e1 in zip(bounds[:-1], bounds[1:]):
        c = count[e0:e1]
        a = np.repeat(owner[e0:e1], c)
        b = np.repeat(first[e0:e1] - prefix[e0:e1], c) + np.arange(prefix[e0], prefix[e0] + len(a))
        i, j = order[a], order[b]
        yield np.minimum(i, j), np.maximum(i, j)


def adjacency(n: int, edges: np.ndarray) -> np.ndarray:
    a = np.zeros((n, n), dtype=np.int8)
    a[edges[:, 0], edges[:, 1]] = 1
    a[edges[:, 1], edges[:, 0]] = 1
    return a


def edges_from_adjacency(adj: np.ndarray) -> np.ndarray:
    i, j = np.nonzero(np.triu(np.asarray(adj), k=1))
    return np.stack((i, j), axis=1)


def static_edges(config: BarSwarmConfig, rng: np.random.Generator) -> np.ndarray | None:
    """Edges of the episode for fixed topologies; None for ``proximity``."""
    n = config.n_bars
    if config.topology == "complete":
        return complete_edges(n)
    if config.topology == "ring":
        return ring_edges(n)
    if config.topology == "random":
        return random_connected_edges(n, config.edge_probability, rng)
    return None
