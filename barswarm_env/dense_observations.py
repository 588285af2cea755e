"""The numpy backend's observations on dense graphs: ``observations.build_observations``' values in fewer calls.

Where ``build_observations`` sorts the (N, N) distance matrix whole (``observations.nearest_neighbors``' dense
path: at most ``FULL_SORT_MAX_N`` bars, or every other bar observed), every neighbour field is computed for
every ordered pair (i, j) on contiguous (N, N + 1) rows first (column N: bar i's own velocity, rotated with
its neighbours' offsets), then one gather through the sorted order picks each bar's n_slots nearest: the
same operations on each value as ``build_observations``, in about 25 numpy calls, into buffers kept here.
"""

from __future__ import annotations

import numpy as np

from .ends_distance import count_nonzero
from .observations import DENSE_ENTRIES_PER_HALF_EDGE, FULL_SORT_MAX_N, NEIGHBOR, ObservationLayout

INF = np.inf


def dense_applies(n: int, n_edges: int, n_slots: int) -> bool:
    """Whether ``build_observations`` sorts whole rows of the distance matrix for N bars and E edges."""
    return n * n <= DENSE_ENTRIES_PER_HALF_EDGE * (2 * n_edges + n) and (n <= FULL_SORT_MAX_N or n_slots >= n)


class DenseObservations:
    """``build_observations`` for N bars whose graph ``dense_applies`` to, with its buffers and views made once.

    ``fields`` is (NEIGHBOR.size, N, N + 1): the slot fields of every ordered pair (i, j), the half lengths'
    and the present rows written once; its distance row is inf off the graph (and at i = j, and column N).
    """

    def __init__(self, layout: ObservationLayout, n: int, width: int | None = None):
        self.layout, self.n, self.k = layout, n, layout.n_slots
        self.width = layout.size if width is None else width
        m = n + 1
        nb = NEIGHBOR
        self.fields = fields = np.empty((nb.size, n, m))
        self.rel = np.zeros((3, n, m))  # x_j - x_i, y_j - y_i, theta_j - theta_i; column N: (vx_i, vy_i, 0)
        self.turned = np.empty((2, 2, n, m))  # (c rx, c ry), (s ry, s rx)
        self.dist = fields[nb.distance.start]
        self.dist_flat = self.dist.reshape(-1)
        self.dist_fill()
        fields[nb.present.start] = 1.0
        self.offsets = np.repeat(m * np.arange(n), n).reshape(n, n)  # row i's first flat entry, per column
        self.fields_flat = fields.reshape(nb.size, -1)
        self.slots = layout.neighbors
        self.edges = None  # the fixed graph's edges, once its entries are known
        self.entries = self.reverse = self.fixed_reverse = None  # (2E,): (i, j), (j, i); the (j, i) for edge_cos
        self.cos_flat = fields[nb.rel_orientation.start + 1].reshape(-1)  # cos(theta_j - theta_i) of (i, j)
        self.template = np.zeros((n, self.width), dtype=np.float32)  # every observation's zeros and half length

    def dist_fill(self) -> None:
        """Every distance inf: off the graph, the diagonal and column N."""
        self.dist.fill(INF)

    def set_half_lengths(self, half_lengths: np.ndarray) -> None:
        """h_j of every pair (i, j); half lengths are fixed per episode's config."""
        self.fields[NEIGHBOR.half_length.start, :, : self.n] = half_lengths[None, :]
        self.template[:, self.layout.own_half_length] = half_lengths[:, None]

    def _entries(self, edges: np.ndarray, fixed: bool) -> np.ndarray:
        """(2E,) flat entries of the edges in the (N, N + 1) distance row: every (i, j), then every (j, i)."""
        if fixed and self.edges is edges:
            self.reverse = self.fixed_reverse
            return self.entries
        m = self.n + 1
        entries = (np.array(((m, 1), (1, m))) @ np.asarray(edges, dtype=np.int64).reshape(-1, 2).T).reshape(-1)
        self.reverse = entries[len(entries) // 2 :]
        if fixed:  # another fixed graph (a new episode's random graph): the previous one's distances cleared
            self.dist_fill()
            self.edges, self.entries, self.fixed_reverse = edges, entries, self.reverse
        return entries

    def edge_cos(self) -> np.ndarray:
        """(E,) cos(theta_i - theta_j) of the last ``build``'s edges (i, j), as a new array: its orientation
        field's entries (j, i), whose argument is theta_i - theta_j (the same subtraction, the same cos)."""
        return self.cos_flat.take(self.reverse)

    def build(self, bars, velocity, edges, edge_d, turn, fixed: bool) -> np.ndarray:
        """``build_observations(layout, position, body_angle, theta, velocity, h, edges, edge_d, width)``
        (``set_half_lengths(h)`` called before) from ``bars`` (3, N): x, y and theta of each bar, and ``turn``
        (2, N): the cos and sin of ``body_angle`` (the frames).

        ``fixed``: ``edges`` is the same graph every call (its entries are kept, the distances outside it stay
        inf); else every distance is refilled.
        """
        n, k, layout, nb = self.n, self.k, self.layout, NEIGHBOR
        cos, sin = turn
        if not fixed:
            self.dist_fill()
        self.dist_flat.put(self._entries(edges, fixed), edge_d)  # (i, j) then (j, i): edge_d twice over
        order = self.dist[:, :n].argsort(axis=1, kind="stable")  # by distance, ties by index
        np.add(order, self.offsets, out=order)  # flat entries of the rows
        rel, turned, fields = self.rel, self.turned, self.fields
        np.subtract(bars[:, None, :], bars[:, :, None], out=rel[:, :, :n])  # p_j - p_i and theta_j - theta_i
        rel[0:2, :, n] = velocity[:, :2].T
        np.multiply(rel[0:2], cos[:, None], out=turned[0])
        np.multiply(rel[1::-1], sin[:, None], out=turned[1])
        pos_, orient = nb.rel_position.start, nb.rel_orientation.start
        np.add(turned[0, 0], turned[1, 0], out=fields[pos_])  # c rx + s ry
        np.subtract(turned[0, 1], turned[1, 1], out=fields[pos_ + 1])  # c ry - s rx
        np.sin(rel[2], out=fields[orient])
        np.cos(rel[2], out=fields[orient + 1])
        obs = self.template.copy()
        vel = obs[:, layout.own_velocity]
        vel[:, 0:2] = fields[pos_ : pos_ + 2, :, n].T  # the own velocity in the body frame
        vel[:, 2] = velocity[:, 2]
        seen = self.fields_flat.take(order[:, :k], axis=1)  # (NEIGHBOR.size, N, k): the k nearest
        block = obs[:, self.slots].reshape(n, k, nb.size)  # layout.neighbor_block(obs)
        block[...] = seen.transpose(1, 2, 0)
        present = np.isfinite(seen[nb.distance.start])
        if count_nonzero(present) < present.size:  # empty slots all zeros (none on the complete graph)
            block[~present] = 0.0
        return obs
