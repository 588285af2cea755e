"""The numpy backend's observations on dense graphs: ``observations.build_observations``' values in fewer calls.

Where ``build_observations`` sorts the (N, N) distance matrix whole (``observations.nearest_neighbors``' dense
path: at most ``FULL_SORT_MAX_N`` bars, or every other bar observed), every neighbour field is computed for
every ordered pair (i, j) on contiguous (N, N + 1) rows first (column N: bar i's own velocity, rotated with
its neighbours' offsets), then one gather through the sorted order picks each bar's n_slots nearest: the
same operations on each value as ``build_observations``, in about 17 numpy calls, into buffers and views kept here.
"""

from __future__ import annotations

import numpy as np

from .numpy_calls import count_nonzero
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
        # y_j - y_i, x_j - x_i, y_j - y_i, theta_j - theta_i; column N: (vy_i, vx_i, vy_i, 0); the y row twice so
        # that the frame's rotation is one product: ((rx, ry), (ry, rx)) is a view of the first three rows
        rel = self.rel = np.zeros((4, n, m))
        s0, s1, s2 = rel.strides
        self.rel_pairs = np.lib.stride_tricks.as_strided(rel[1:], (2, 2, n, m), (-s0, s0, s1, s2), writeable=False)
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
        self.full_rows = False  # the fixed graph gives every bar k neighbours
        self.cos_flat = fields[nb.rel_orientation.start + 1].reshape(-1)  # cos(theta_j - theta_i) of (i, j)
        # the observation's image: its zeros and half lengths written once, its velocity and slots every build
        # (every slot is written every build), then copied out
        image = self.image = np.zeros((n, self.width), dtype=np.float32)
        self.own_xy, self.own_turn = image[:, layout.own_velocity][:, 0:2], image[:, layout.own_velocity][:, 2]
        k = self.k
        self.block = image[:, self.slots].reshape(n, k, nb.size)  # layout.neighbor_block
        self.seen = np.empty((nb.size, n, k))  # the k nearest's fields
        self.seen_t, self.seen_present = self.seen.transpose(1, 2, 0), np.empty((n, k), dtype=bool)
        self.seen_dist = self.seen[nb.distance.start]
        # every view a build reads or writes, made once (a view costs about a tenth of the call that reads it)
        pos_, orient = nb.rel_position.start, nb.rel_orientation.start
        self.dist_n, self.rel_n, self.rel_t = self.dist[:, :n], rel[:, :, :n], rel[3]
        self.rel_v, self.rel_vy = rel[0:2, :, n], rel[2, :, n]
        t = self.turned
        self.t_cx, self.t_cy, self.t_sy, self.t_sx = *t[0], *t[1]
        self.f_x, self.f_y, self.f_sin, self.f_cos = fields[pos_], fields[pos_ + 1], fields[orient], fields[orient + 1]
        self.f_own = fields[pos_ : pos_ + 2, :, n].T  # the own velocity in the body frame
        self._bars = self._turn = None  # the arrays the views below are of (``_bind``)

    def dist_fill(self) -> None:
        """Every distance inf: off the graph, the diagonal and column N."""
        self.dist.fill(INF)

    def set_half_lengths(self, half_lengths: np.ndarray) -> None:
        """h_j of every pair (i, j); half lengths are fixed per episode's config."""
        self.fields[NEIGHBOR.half_length.start, :, : self.n] = half_lengths[None, :]
        self.image[:, self.layout.own_half_length] = half_lengths[:, None]

    def _bind(self, bars: np.ndarray, turn: np.ndarray) -> None:
        """Views of the caller's (3, N) bars and (2, N) frames, kept while the caller passes the same arrays."""
        self._bars, self._turn = bars, turn
        self.bars_j, self.bars_i = bars[:, None, :], bars[:, :, None]
        self.frames = turn[:, None, :, None]  # (cos, sin) of each bar i, against its (N, N + 1) row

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
            degrees = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=self.n)
            self.full_rows = bool(degrees.min() >= self.k)  # every bar has k neighbours on the graph
        return entries

    def edge_cos(self) -> np.ndarray:
        """(E,) cos(theta_i - theta_j) of the last ``build``'s edges (i, j), as a new array: its orientation
        field's entries (j, i), whose argument is theta_i - theta_j (the same subtraction, the same cos)."""
        return self.cos_flat.take(self.reverse)

    def build(self, bars, velocity, edges, edge_d, turn, fixed: bool, finite: bool = False) -> np.ndarray:
        """``build_observations(layout, position, body_angle, theta, velocity, h, edges, edge_d, width)``
        (``set_half_lengths(h)`` called before) from ``bars`` (4, N): y, x, y and theta of each bar (the y row
        twice: see ``rel``), and ``turn`` (2, N): the cos and sin of ``body_angle`` (the frames).

        ``fixed``: ``edges`` is the same graph every call (its entries are kept, the distances outside it stay
        inf); else every distance is refilled. ``finite``: every ``edge_d`` is finite (the caller knows it), so
        that on a fixed graph giving every bar k neighbours no slot is empty, which is then not tested.
        """
        if bars is not self._bars or turn is not self._turn:
            self._bind(bars, turn)
        if not fixed:
            self.dist_fill()
        self.dist_flat.put(self._entries(edges, fixed), edge_d)  # (i, j) then (j, i): edge_d twice over
        order = self.dist_n.argsort(axis=1, kind="stable")  # by distance, ties by index
        np.add(order, self.offsets, out=order)  # flat entries of the rows
        np.subtract(self.bars_j, self.bars_i, out=self.rel_n)  # p_j - p_i and theta_j - theta_i
        self.rel_v[...] = velocity[:, 1::-1].T  # (setitem: np.copyto's Python dispatcher costs more than the copy)
        self.rel_vy[...] = velocity[:, 1]
        np.multiply(self.rel_pairs, self.frames, out=self.turned)  # (c rx, c ry), (s ry, s rx)
        np.add(self.t_cx, self.t_sy, out=self.f_x)  # c rx + s ry
        np.subtract(self.t_cy, self.t_sx, out=self.f_y)  # c ry - s rx
        np.sin(self.rel_t, out=self.f_sin)
        np.cos(self.rel_t, out=self.f_cos)
        self.own_xy[...] = self.f_own  # the own velocity in the body frame (cast to float32)
        self.own_turn[...] = velocity[:, 2]
        # (NEIGHBOR.size, N, k): the k nearest (mode="clip": the indices are in range; the default mode takes into
        # a temporary first)
        self.fields_flat.take(order[:, : self.k], axis=1, out=self.seen, mode="clip")
        block = self.block
        block[...] = self.seen_t
        if finite and fixed and self.full_rows:  # every slot holds a neighbour at a finite distance
            return self.image.copy()
        present = np.isfinite(self.seen_dist, out=self.seen_present)
        if count_nonzero(present) < present.size:  # empty slots all zeros (none on the complete graph)
            block[~present] = 0.0
        return self.image.copy()
