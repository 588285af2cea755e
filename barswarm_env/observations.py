"""Per-agent observations, their named slices, and the global state.

Every agent observes, in its own body frame (x along the bar towards end B):

=================  ========================  ==========================================
slice              entries                   meaning
=================  ========================  ==========================================
own_velocity       3                         (v_forward, v_side) m/s, omega rad/s
own_half_length    1                         h_i, m
robot_heading      4 (unicycle only)         (sin, cos) of robot A's, B's heading - bar angle
robot_offset       4 (unicycle only)         robot A's, B's control point - bar end, m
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


class ObservationLayout:
    """Named slices of one agent's observation vector, for ``n_slots`` neighbours."""

    own_velocity = slice(0, 3)
    own_half_length = slice(3, 4)
    #: unicycle embodiment only: (sin, cos) of robot A's then B's heading relative to the bar
    robot_heading = slice(4, 8)
    #: unicycle embodiment only: robot A's then B's control point minus its bar end, bar frame (m)
    robot_offset = slice(8, 12)

    def __init__(self, n_slots: int, robots: bool = False):
        self.n_slots = int(n_slots)
        self.robots = bool(robots)
        self.own_size = 12 if self.robots else 4

    def __repr__(self) -> str:
        return f"ObservationLayout(n_slots={self.n_slots}, robots={self.robots})"

    def __eq__(self, other) -> bool:
        return isinstance(other, ObservationLayout) and (other.n_slots, other.robots) == (self.n_slots, self.robots)

    def __hash__(self) -> int:
        return hash((self.n_slots, self.robots))

    @property
    def neighbors(self) -> slice:
        return slice(self.own_size, self.size)

    @property
    def size(self) -> int:
        return self.own_size + self.n_slots * NEIGHBOR.size

    def neighbor_block(self, obs: np.ndarray) -> np.ndarray:
        """View ``obs[..., neighbors]`` as ``[..., n_slots, NEIGHBOR.size]``."""
        obs = np.asarray(obs)
        return obs[..., self.neighbors].reshape(obs.shape[:-1] + (self.n_slots, NEIGHBOR.size))

    def space(self) -> spaces.Box:
        own_low = (-INF, -INF, -INF, 0.0) + ((-1.0,) * 4 + (-INF,) * 4 if self.robots else ())
        own_high = (INF, INF, INF, INF) + ((1.0,) * 4 + (INF,) * 4 if self.robots else ())
        low = np.array(own_low + NEIGHBOR.low * self.n_slots, dtype=np.float32)
        high = np.array(own_high + NEIGHBOR.high * self.n_slots, dtype=np.float32)
        return spaces.Box(low, high, dtype=np.float32)


def rotate_into(vec: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Rotate world vectors ``[..., 2]`` by -angle (given its cos, sin broadcastable to ``[...]``)."""
    x, y = vec[..., 0], vec[..., 1]
    return np.stack((cos * x + sin * y, cos * y - sin * x), axis=-1)


def nearest_neighbors(distance_matrix: np.ndarray, n_slots: int) -> np.ndarray:
    """Indices (N, n_slots) of the nearest graph neighbours; inf marks a non-neighbour."""
    if n_slots < distance_matrix.shape[1]:
        part = np.argpartition(distance_matrix, n_slots - 1, axis=1)[:, :n_slots]
    else:
        part = np.broadcast_to(np.arange(distance_matrix.shape[1]), distance_matrix.shape)
    keys = np.take_along_axis(distance_matrix, part, axis=1)
    order = np.lexsort((part, keys), axis=1)  # by distance, ties by index
    return np.take_along_axis(part, order, axis=1)[:, :n_slots]


def build_observations(layout, position, body_angle, theta, velocity, half_lengths, distance_matrix):
    """Observations (N, layout.size) float32.

    ``position`` (N, 2), ``body_angle`` (N,) the physical angle defining each frame,
    ``theta`` (N,) wrapped orientations, ``velocity`` (N, 3) world (vx, vy, omega),
    ``distance_matrix`` (N, N) segment distances on graph edges, inf elsewhere.
    """
    n, k = len(position), layout.n_slots
    cos, sin = np.cos(body_angle), np.sin(body_angle)
    idx = nearest_neighbors(distance_matrix, k)
    dist = np.take_along_axis(distance_matrix, idx, axis=1)
    present = np.isfinite(dist)
    obs = np.zeros((n, layout.size), dtype=np.float32)
    obs[:, layout.own_velocity] = np.column_stack((rotate_into(velocity[:, :2], cos, sin), velocity[:, 2]))
    obs[:, layout.own_half_length] = half_lengths[:, None]
    block = np.zeros((n, k, NEIGHBOR.size))
    block[..., NEIGHBOR.rel_position] = rotate_into(position[idx] - position[:, None], cos[:, None], sin[:, None])
    dtheta = theta[idx] - theta[:, None]
    block[..., NEIGHBOR.rel_orientation] = np.stack((np.sin(dtheta), np.cos(dtheta)), axis=-1)
    block[..., NEIGHBOR.distance] = np.where(present, dist, 0.0)[..., None]
    block[..., NEIGHBOR.half_length] = half_lengths[idx][..., None]
    block[..., NEIGHBOR.present] = present[..., None]
    block[~present] = 0.0
    obs[:, layout.neighbors] = block.reshape(n, -1)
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
