"""Per-agent observations, their named slices, and the global state.

Every agent observes, in its own body frame (x along the bar towards end B):

=================  ========================  ==========================================
slice              entries                   meaning
=================  ========================  ==========================================
own_velocity       3                         (v_forward, v_side) m/s, omega rad/s
own_half_length    1                         h_i, m
(body fields)      Embodiment.observation_fields, e.g. the unicycles' robot_heading
                                             and robot_offset (``embodiments.unicycle``)
neighbors          n_slots x NEIGHBOR.size   the n_slots nearest graph neighbours by
                                             segment distance, nearest first
=================  ========================  ==========================================

and each neighbour slot holds (``NEIGHBOR`` slices):

=================  =====  ===================================================
rel_position       2      p_j - p_i rotated into i's frame, m
rel_orientation    2      (sin, cos)(theta_j - theta_i), wrapped orientations
distance           1      segment distance d_ij, m
half_length        1      h_j, m
present            1      1 if the slot holds a neighbour, else 0 (slot zeros)
=================  =====  ===================================================

Read observations through these slices (``obs[..., layout.own_velocity]``,
``layout.neighbor_block(obs)[..., NEIGHBOR.distance]``), never magic indices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

INF = np.inf


class NeighborFields:
    """Slices inside one neighbour slot."""

    rel_position = slice(0, 2)
    rel_orientation = slice(2, 4)
    distance = slice(4, 5)
    half_length = slice(5, 6)
    present = slice(6, 7)
    size = 7
    low = (-INF, -INF, -1.0, -1.0, 0.0, 0.0, 0.0)
    high = (INF, INF, 1.0, 1.0, INF, INF, 1.0)


NEIGHBOR = NeighborFields()


@dataclass(frozen=True)
class ObsField:
    """A named block of an agent's own observation: ``size`` entries bounded by ``low`` and ``high``."""

    name: str
    size: int
    low: float
    high: float
    doc: str = ""


#: The own block every body observes, first: its velocity and its half length.
COMMON_OWN_FIELDS = (
    ObsField("own_velocity", 3, -INF, INF, "(v_forward, v_side) m/s, omega rad/s"),
    ObsField("own_half_length", 1, 0.0, INF, "h_i, m"),
)


class ObservationLayout:
    """Named slices of one agent's observation vector, for ``n_slots`` neighbours.

    The own block is ``COMMON_OWN_FIELDS`` followed by the embodiment's ``body_fields``
    (``Embodiment.observation_fields``), each available as an attribute slice of its name
    (``layout.robot_offset`` for unicycles); the neighbour slots follow.
    """

    own_velocity = slice(0, 3)
    own_half_length = slice(3, 4)

    def __init__(self, n_slots: int, body_fields: tuple[ObsField, ...] = ()):
        self.n_slots = int(n_slots)
        self.body_fields = tuple(body_fields)
        start = 0
        for f in COMMON_OWN_FIELDS + self.body_fields:
            setattr(self, f.name, slice(start, start + f.size))
            start += f.size
        self.own_size = start

    def __repr__(self) -> str:
        names = [f.name for f in self.body_fields]
        return f"ObservationLayout(n_slots={self.n_slots}, body_fields={names})"

    def __eq__(self, other) -> bool:
        return isinstance(other, ObservationLayout) and (other.n_slots, other.body_fields) == (
            self.n_slots,
            self.body_fields,
        )

    def __hash__(self) -> int:
        return hash((self.n_slots, self.body_fields))

    @property
    def neighbors(self) -> slice:
        return slice(self.own_size, self.size)

    @property
    def size(self) -> int:
        return self.own_size + self.n_slots * NEIGHBOR.size

    @property
    def kernel_fields(self) -> np.ndarray:
        """Offsets for ``kernels.shares_and_observations``: own velocity, own half length, own size,
        slot size, then the slot's rel_position, sin, cos, distance, half_length, present."""
        nb = NEIGHBOR
        return np.array(
            (
                self.own_velocity.start, self.own_half_length.start, self.own_size, nb.size,
                nb.rel_position.start, nb.rel_orientation.start, nb.rel_orientation.start + 1,
                nb.distance.start, nb.half_length.start, nb.present.start,
            ),
            dtype=np.int64,
        )  # fmt: skip

    def neighbor_block(self, obs: np.ndarray) -> np.ndarray:
        """View ``obs[..., neighbors]`` as ``[..., n_slots, NEIGHBOR.size]``."""
        obs = np.asarray(obs)
        return obs[..., self.neighbors].reshape(obs.shape[:-1] + (self.n_slots, NEIGHBOR.size))

    def space(self) -> spaces.Box:
        own = COMMON_OWN_FIELDS + self.body_fields
        own_low = tuple(v for f in own for v in (f.low,) * f.size)
        own_high = tuple(v for f in own for v in (f.high,) * f.size)
        low = np.array(own_low + NEIGHBOR.low * self.n_slots, dtype=np.float32)
        high = np.array(own_high + NEIGHBOR.high * self.n_slots, dtype=np.float32)
        return spaces.Box(low, high, dtype=np.float32)


def rotate_into(vec: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Rotate world vectors ``[..., 2]`` by -angle (given its cos, sin broadcastable to ``[...]``)."""
    x, y = vec[..., 0], vec[..., 1]
    return np.stack((cos * x + sin * y, cos * y - sin * x), axis=-1)


#: ``nearest_neighbors`` uses an (N, N) distance matrix when it has at most this many
#: entries per half-edge (complete and dense random graphs: fewer, faster numpy calls),
#: else a sort of the edge list (memory O(E)). Both give the same neighbours.
DENSE_ENTRIES_PER_HALF_EDGE = 8
#: Up to this many agents the dense path sorts whole rows (one call, faster than partitioning).
FULL_SORT_MAX_N = 48


def nearest_neighbors(
    n: int, edges: np.ndarray, edge_d: np.ndarray, n_slots: int, flat: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The ``n_slots`` nearest graph neighbours of every agent, from the edge list.

    ``edges`` (E, 2) pairs i < j with segment distances ``edge_d`` (E,). Returns
    ``(idx, dist)``, both (N, n_slots): neighbours by distance, ties by index (as
    ``kernels.shares_and_observations``); a slot without a neighbour has ``dist`` inf
    (a NaN distance sorts last and is not finite either). ``flat``: ``matrix_entries(n, edges)``, if the
    caller keeps it for a fixed graph.
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    edge_d = np.asarray(edge_d, dtype=float)
    if n * n <= DENSE_ENTRIES_PER_HALF_EDGE * (2 * len(edges) + n):
        return _nearest_dense(n, edges, edge_d, n_slots, flat)
    return _nearest_sparse(n, edges, edge_d, n_slots)


def matrix_entries(n: int, edges: np.ndarray) -> np.ndarray:
    """(2E,) flat entries of the edges in an (N, N) matrix: every (i, j) (i n + j), then every (j, i) (i + j n)."""
    return (np.array(((n, 1), (1, n))) @ np.asarray(edges, dtype=np.int64).reshape(-1, 2).T).reshape(-1)


def _nearest_sparse(n, edges, edge_d, k):
    """Sort the 2E directed edges by (agent, distance, neighbour); keep each agent's first k."""
    src = np.concatenate((edges[:, 0], edges[:, 1]))
    dst = np.concatenate((edges[:, 1], edges[:, 0]))
    dd = np.concatenate((edge_d, edge_d))
    order = np.lexsort((dst, dd, src))
    src, dst, dd = src[order], dst[order], dd[order]
    rank = np.arange(len(src)) - np.searchsorted(src, src, side="left")
    sel = rank < k
    idx = np.zeros((n, k), dtype=np.int64)
    dist = np.full((n, k), INF)
    idx[src[sel], rank[sel]] = dst[sel]
    dist[src[sel], rank[sel]] = dd[sel]
    return idx, dist


def _nearest_dense(n, edges, edge_d, k, flat=None):
    """Partition each row of the (N, N) distance matrix (inf off the graph), then order the k chosen."""
    dm = np.empty(n * n)
    dm.fill(INF)  # np.full's values, without its Python wrapper
    dm.put(matrix_entries(n, edges) if flat is None else flat, edge_d)  # (i, j) then (j, i): edge_d twice over
    dm = dm.reshape(n, n)
    if n <= FULL_SORT_MAX_N or k >= n:  # a stable sort keeps index order among equal distances
        idx = dm.argsort(axis=1, kind="stable")[:, :k]
        dm.sort(axis=1, kind="stable")  # the same permutation of each row: the values take_along_axis would read
        return idx, dm[:, :k]
    part = np.argpartition(dm, k, axis=1)  # the k smallest first (any order), then the (k+1)-th
    after = np.take_along_axis(dm, part[:, k : k + 1], axis=1)[:, 0]
    part = part[:, :k]
    keys = np.take_along_axis(dm, part, axis=1)
    # argpartition breaks a tie between the k-th and (k+1)-th distance arbitrarily: sort those rows stably
    last = keys.max(axis=1)
    tied = np.isfinite(last) & (last == after)
    if tied.any():
        part = part.copy()
        part[tied] = np.argsort(dm[tied], axis=1, kind="stable")[:, :k]
        keys = np.take_along_axis(dm, part, axis=1)
    order = np.lexsort((part, keys), axis=1)  # by distance, ties by index
    idx = np.take_along_axis(part, order, axis=1)[:, :k]
    return idx, np.take_along_axis(dm, idx, axis=1)


def build_observations(
    layout, position, body_angle, theta, velocity, half_lengths, edges, edge_d, width=None, flat=None, turn=None
):
    """Observations (N, layout.size) float32, or (N, width) with zeros after the layout's columns.

    ``position`` (N, 2), ``body_angle`` (N,) the physical angle defining each frame,
    ``theta`` (N,) wrapped orientations, ``velocity`` (N, 3) world (vx, vy, omega),
    ``edges`` (E, 2) graph edges i < j and ``edge_d`` (E,) their segment distances; ``flat``:
    ``matrix_entries(N, edges)`` if the caller keeps it; ``turn``: a (2, N) array the frames' cos and sin
    are written into (else a new one), or, with ``body_angle`` None, that hold them already.
    Memory O(N * n_slots + E) (an (N, N) matrix only for graphs that dense).
    """
    n, k = len(position), layout.n_slots
    turn = np.empty((2, n)) if turn is None else turn
    if body_angle is not None:
        np.cos(body_angle, out=turn[0])
        np.sin(body_angle, out=turn[1])
    cos, sin = turn
    idx, dist = nearest_neighbors(n, edges, edge_d, k, flat)
    obs = np.zeros((n, layout.size if width is None else width), dtype=np.float32)
    obs[:, layout.own_half_length] = half_lengths[:, None]
    # every field in float64 on contiguous (N, k + 1) rows (column k: the own velocity, rotated with the
    # neighbours' offsets), then one cast into the slots (float32 as a float64 block copied in would be)
    bars = np.empty((4, n))  # x, y, theta, h of each bar: one gather for the k neighbours
    bars[0:2], bars[2], bars[3] = position.T, theta, half_lengths
    seen = bars.take(idx, axis=1)  # (4, N, k)
    rel = np.zeros((3, n, k + 1))
    np.subtract(seen[:3], bars[:3, :, None], out=rel[:, :, :k])  # p_j - p_i and theta_j - theta_i
    rel[0:2, :, k] = velocity[:, :2].T
    ahead, aside = rel[0:2] * cos[:, None], rel[1::-1] * sin[:, None]  # (c rx, c ry), (s ry, s rx)
    fields = np.empty((NEIGHBOR.size, n, k + 1))
    pos_, orient = NEIGHBOR.rel_position.start, NEIGHBOR.rel_orientation.start
    np.add(ahead[0], aside[0], out=fields[pos_])  # c rx + s ry
    np.subtract(ahead[1], aside[1], out=fields[pos_ + 1])  # c ry - s rx
    vel = obs[:, layout.own_velocity]
    vel[:, 0:2] = fields[pos_ : pos_ + 2, :, k].T  # the own velocity in the body frame
    vel[:, 2] = velocity[:, 2]
    np.sin(rel[2], out=fields[orient])  # (column k: sin 0 and cos 0, not read)
    np.cos(rel[2], out=fields[orient + 1])
    fields = fields[:, :, :k]
    fields[NEIGHBOR.distance.start] = dist
    fields[NEIGHBOR.half_length.start] = seen[3]
    fields[NEIGHBOR.present.start] = 1.0
    block = layout.neighbor_block(obs)  # (N, k, NEIGHBOR.size) view of obs
    block[...] = fields.transpose(1, 2, 0)
    present = np.isfinite(dist)
    if np.count_nonzero(present) < present.size:  # empty slots all zeros (none on the complete graph)
        block[~present] = 0.0
    return obs


#: Columns of one bar's row in the global state.
STATE_FIELDS = ("x", "y", "sin_theta", "cos_theta", "vx", "vy", "omega", "half_length")


def state_space(n_bars: int) -> spaces.Box:
    low = np.tile(np.array((-INF, -INF, -1, -1, -INF, -INF, -INF, 0), dtype=np.float32), n_bars)
    high = np.tile(np.array((INF, INF, 1, 1, INF, INF, INF, INF), dtype=np.float32), n_bars)
    return spaces.Box(low, high, dtype=np.float32)


def build_state(position, theta, velocity, half_lengths) -> np.ndarray:
    """Global state (N * 8,) float32 in the world frame, rows in ``STATE_FIELDS`` order."""
    rows = np.column_stack((position, np.sin(theta), np.cos(theta), velocity, half_lengths))
    return rows.astype(np.float32).ravel()
