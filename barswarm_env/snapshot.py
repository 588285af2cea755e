"""One step's derived quantities (graph, pair distances, J shares, observations) from the world state.

Two interchangeable backends turn actions into the world's commands and compute
the same ``Snapshot``: ``NumpyBackend`` (the readable reference, built from
geometry / graph / observations / metrics) and ``NumbaBackend`` (the fused
kernels of ``kernels``, used when numba is installed). ``tests/barswarm_env/test_kernels.py`` checks that they agree.
Neither holds an N x N array for the proximity topology (memory O(N) at fixed density);
``pair_distance_extremes`` gives the all-pairs min and max in O(N) memory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import kernels
from .actions import body_to_world, clipped
from .columns import ANGLE, KERNEL_COLUMNS, OMEGA, VX
from .consensus import PAPER, consensus_mode
from .dense_observations import DenseObservations, dense_applies
from .ends_distance import FACTOR_CACHE_PAIRS, PairPlan, Workspace, bar_ends, end_scales, ends_distance
from .geometry import segment_closest, unit, wrap_angles
from .graph import complete_edges, proximity_candidates
from .metrics import barrier_of, barrier_terms, diameter_exceeds
from .numpy_calls import bincount, clip, count_nonzero
from .observations import ObservationLayout, build_observations, matrix_entries
from .scenarios.spawn import first_clear_numpy

if TYPE_CHECKING:
    from .config import BarSwarmConfig

#: Set BARSWARM_BACKEND=numpy to force the numpy reference path.
BACKEND_ENV_VAR = "BARSWARM_BACKEND"


@dataclass(slots=True)  # built every step: a slotted instance is quicker to make
class Snapshot:
    theta: np.ndarray  # (N,) wrapped orientations
    edges: np.ndarray  # (E, 2) graph edges i < j
    edge_d: np.ndarray  # (E,) segment distance of each edge
    shares: np.ndarray  # (N,) each agent's share of J
    lyapunov: float
    obs: np.ndarray  # (N, layout.size + the scenario's columns) float32
    widest_edge: float | None = None  # edge_d.max() (-inf without edges) when the backend computed it, else None
    #: ``kernels.diameter_bounds``' answer for the aggregation record (1 above, 0 not, -1 undecided) when the
    #: backend computed it (the compiled proximity graph), else None
    spread_bound: int | None = None


class NumpyBackend:
    """Reference backend: the readable numpy modules, step by step (their values in fewer numpy calls where the
    step is hot: the fixed graph's indices kept, the frames' cos and sin shared by the snapshot and the next
    commands)."""

    #: the spawn sampler's distance test
    first_clear = staticmethod(first_clear_numpy)
    #: the aggregation record's test: is the swarm's diameter above a threshold
    diameter_exceeds = staticmethod(diameter_exceeds)

    def __init__(self, cfg: BarSwarmConfig, layout: ObservationLayout, extra: int = 0):
        self.cfg, self.layout = cfg, layout
        self.width = layout.size + extra  # the observation rows: the layout's, then ``extra`` scenario columns
        self.h = cfg.half_lengths  # once: the config's property builds a new array per call
        self._scales = end_scales(self.h)
        self._static, self._plan = None, None  # the fixed graph's edges, their PairPlan, (2, E) ends, matrix entries
        self._scale = np.array((cfg.max_speed, cfg.max_speed, cfg.max_turn_rate))
        mode = consensus_mode(cfg.consensus)
        self._consensus, self._paper = mode.potential, mode.code == PAPER
        self._barrier = barrier_of(cfg)  # (offset, floor); the config is frozen
        # the potentials' and shares' scalars as 0-d arrays (the same floats; an array operand is the cheaper call)
        self._gain, self._one, self._half = np.array(cfg.consensus_gain), np.ones(()), np.array(0.5)
        self._half_attraction, self._repulsion = np.array(0.5 * cfg.attraction), np.array(cfg.repulsion)
        # cos and sin of the wrapped orientations (the bars' unit vectors) and of the body angles (the frames),
        # then (-sin, cos) of the body angles: the commands' rotation is the last two (2, N) blocks
        # y, x, y, theta (wrapped) and body angle of each bar, every snapshot (theta copied out: the snapshot's),
        # bar_ends's table of the bars' ends, and the views read of them
        bars = self._bars = np.empty((5, cfg.n_bars))  # y, x, y (the dense observations' layout), theta, angle
        self._bars_y, self._bars_xy, self._bars_theta, self._bars_angle = bars[0], bars[1:3], bars[3], bars[4]
        self._bars_dense, self._bars_angles = bars[0:4], bars[3:5]
        self._table = np.empty((3, 2, cfg.n_bars))
        trig = self._trig = np.empty((6, cfg.n_bars))
        self._trig_cos, self._trig_sin, self._u = trig[0:4:2], trig[1:4:2], trig[0:2]
        self._rotation, self._rotation_state = trig[2:6].reshape(2, 2, cfg.n_bars), None
        self._minus_sin, self._cos_again = trig[4], trig[5]
        self._turn, self._turn_state = trig[2:4], None
        self._parts = np.empty((2, 2, cfg.n_bars))  # (f cos, f sin), (-s sin, s cos)
        self._world_xy = np.empty((2, cfg.n_bars))  # their sums, contiguous (a strided output costs more than a copy)
        self._write = self._write_views = None  # the last command buffer and its views (``_views_of``)
        self._within = None  # the last actions ``clipped`` found finite and in [-1, 1]
        self._dense = None  # DenseObservations, made at the first snapshot whose graph is dense
        self._spaces: dict[int, Workspace] = {}  # the proximity graph's ends_distance workspaces, by batch size

    def clipped(self, act: np.ndarray, low: float, high: float) -> bool:
        """``actions.clipped`` (the step's test for ``ActionOutOfBoundsWarning``), decided in three calls when
        every action is in [low, high] (clipping changes nothing; NaN or inf would change). Such an array, in
        [-1, 1], is noted: the step's ``commands`` on that array object skip their finiteness test and their clip
        (the env passes them the array it tested, unchanged; any other array is tested again)."""
        self._within = None
        bounds = _UNIT_BOUNDS if low == -1.0 and high == 1.0 else (low, high)  # as 0-d arrays: the cheaper call
        if not count_nonzero(clip(act, *bounds) != act):
            if low >= -1.0 and high <= 1.0:
                self._within = act
            return False
        return clipped(act, low, high)

    def commands(self, act: np.ndarray, state: np.ndarray, write: np.ndarray) -> bool:
        """Bars: fill the world's command buffer from (N, 3) body-frame actions; False if one is not finite.

        ``actions.body_to_world``'s values of the clipped actions: (cos f - sin s, sin f + cos s, turn) with f, s
        and turn scaled by max_speed and max_turn_rate, the cos and sin the last snapshot's of this state.
        """
        within, self._within = act is self._within, None  # ``clipped`` found it finite and in [-1, 1]
        if not within and count_nonzero(np.isfinite(act)) < act.size:
            return False
        n = len(act)
        bars_rows, out, forward_sideways, world_xy = self._views_of(write, n)
        bars_rows[...] = state[:, VX : OMEGA + 1]
        if act.dtype != np.float64:  # scaled in its own precision (a scalar keeps it), as body_to_world does
            body_to_world(clip(act, -1.0, 1.0), state[:, ANGLE], self.cfg, out=out)
            return True
        if within:  # clipping to [-1, 1] returns it unchanged
            np.multiply(act, self._scale, out=out)  # forward, sideways * max_speed, turn * max_turn_rate
        else:
            clip(act, -1.0, 1.0, out=out)
            np.multiply(out, self._scale, out=out)
        parts = self._parts  # f (cos, sin) and s (-sin, cos) in one product: c f - s s as c f + (-s) s, the same
        np.multiply(self._rotation_of(state), forward_sideways, out=parts)
        np.add(parts[0], parts[1], out=self._world_xy)
        world_xy[...] = self._world_xy  # over f, s; the turn column is final
        return True

    def _views_of(self, write: np.ndarray, n: int) -> tuple:
        """(the bars' rows, the controls' rows, their f and s as (2, 1, N), their x and y as (2, N)) of a command
        buffer, kept while the world passes the same buffer."""
        if write is not self._write or len(self._write_views[0]) != n:
            out = write[n:]
            self._write, self._write_views = write, (write[:n], out, out.T[:2, None, :], out[:, :2].T)
        return self._write_views

    def _rotation_of(self, state: np.ndarray) -> np.ndarray:
        """(2, 2, N): (cos, sin) and (-sin, cos) of ``state``'s body angles (the cos and sin ``_turn_of``'s)."""
        if state is not self._rotation_state:
            turn = self._turn_of(state)
            np.negative(turn[1], out=self._minus_sin)
            self._cos_again[...] = turn[0]
            self._rotation_state = state
        return self._rotation

    def _turn_of(self, state: np.ndarray) -> np.ndarray:
        """(cos, sin) of ``state``'s body angles: kept from its snapshot, else computed."""
        if state is not self._turn_state:
            np.cos(state[:, ANGLE], out=self._turn[0])
            np.sin(state[:, ANGLE], out=self._turn[1])
            self._turn_state = state
        return self._turn

    def snapshot(self, state, static_edges) -> Snapshot:
        cfg, h = self.cfg, self.h
        xy = self._bars_xy
        xy[...] = state[:, :2].T  # (setitem: np.copyto's Python dispatcher costs more than the copy)
        self._bars_y[...] = state[:, 1]
        self._bars_angle[...] = state[:, ANGLE]
        theta = wrap_angles(self._bars_angle, out=self._bars_theta).copy()
        np.cos(self._bars_angles, out=self._trig_cos)  # unit(theta) (bar_ends's layout, components first), frames
        np.sin(self._bars_angles, out=self._trig_sin)
        self._rotation_state = None
        self._turn_state, u, pos = state, self._u, state[:, :2]
        if static_edges is None:  # proximity: grid candidates by midpoint distance (O(N)), then exact distance
            edges = proximity_candidates(pos, h, cfg.interaction_radius)
            ends, flat = edges.T, None
            if len(edges) <= FACTOR_CACHE_PAIRS:  # a workspace per batch size, kept
                space = self._spaces.get(len(edges))
                if space is None:
                    if len(self._spaces) >= WORKSPACES_KEPT:
                        self._spaces.clear()
                    space = self._spaces[len(edges)] = Workspace(len(edges))
                plan = PairPlan(ends[0], ends[1], cfg.n_bars, space)
                d = ends_distance(bar_ends(xy, u, h, self._scales, self._table), plan)
            else:
                d = pair_distances(pos, u.T, h, ends[0], ends[1])
            keep = d <= cfg.interaction_radius
            edges, d = edges[keep], d[keep]
            ends = np.ascontiguousarray(edges.T)
        else:
            edges = static_edges
            if self._static is not static_edges:  # a fixed graph: its indices once (large ones: no copies kept)
                small = len(static_edges) <= FACTOR_CACHE_PAIRS
                ends = np.ascontiguousarray(static_edges.T) if small else static_edges.T
                plan = PairPlan(ends[0], ends[1], cfg.n_bars) if len(static_edges) <= PAIR_BLOCK else None
                flat = matrix_entries(cfg.n_bars, static_edges) if small else None
                dense = dense_applies(cfg.n_bars, len(static_edges), self.layout.n_slots)
                complete = 2 * len(static_edges) == cfg.n_bars * (cfg.n_bars - 1)  # (i < j edges, none twice)
                self._static, self._plan = static_edges, (plan, ends, flat, dense, complete)
            plan, ends, flat, dense, complete = self._plan
            if plan is None:
                d = pair_distances(pos, u.T, h, ends[0], ends[1])
            else:
                d = ends_distance(bar_ends(xy, u, h, self._scales, self._table), plan)
        velocity = state[:, VX : OMEGA + 1]
        if static_edges is None:
            dense, complete = dense_applies(cfg.n_bars, len(edges), self.layout.n_slots), False
        if dense:
            if self._dense is None:
                self._dense = DenseObservations(self.layout, cfg.n_bars, self.width)
                self._dense.set_half_lengths(h)
            fixed = static_edges is not None
            finite = fixed and plan is not None and plan.space is not None and plan.space.finite  # every d
            obs = self._dense.build(self._bars_dense, velocity, edges, d, self._turn, fixed, finite)
        else:  # body_angle None: the frames' cos and sin are in _turn
            obs = build_observations(self.layout, pos, None, theta, velocity, h, edges, d, self.width, flat, self._turn)
        values = self._edge_values(d, ends, theta, dense)
        half = np.multiply(self._half, values)  # agent_shares: each edge's value half to each end
        shares = bincount(ends[0], half, cfg.n_bars) + bincount(ends[1], half, cfg.n_bars)
        total = float(np.add.reduce(values))  # values.sum() without its Python wrappers: the same sum
        widest = (np.maximum.reduce(d) if len(d) else -np.inf) if complete else None  # edge_d.max(), as the env's
        return Snapshot(theta, edges, d, shares, total, obs, widest)

    def _edge_values(self, d: np.ndarray, ends: np.ndarray, theta: np.ndarray, dense: bool) -> np.ndarray:
        """``metrics.edge_potential``'s values (the same operations): the centreline barrier b / d without an
        ``np.errstate`` when no distance is 0 (then nothing is divided by zero); the paper's consensus term from
        the dense observations' cos(theta_i - theta_j) when they computed it (the same argument, the same cos)."""
        cfg = self.cfg
        offset, floor = self._barrier
        values = np.multiply(self._half_attraction, d)  # 0.5 * attraction * d
        values *= d
        if offset == 0.0 and floor == 0.0 and count_nonzero(d) == len(d):
            values += np.divide(self._repulsion, d)
        else:
            values += barrier_terms(d, cfg.repulsion, offset, floor)[0]
        if dense and self._paper:  # k_c (1 - cos(theta_i - theta_j)), consensus.py's paper potential
            term = self._dense.edge_cos()
            np.subtract(self._one, term, out=term)
            np.multiply(self._gain, term, out=term)
        else:
            ends_theta = theta.take(ends)
            term = self._consensus(np.subtract(ends_theta[0], ends_theta[1]), cfg.consensus_gain)
        values += term
        return values


#: [-1, 1], the actions' bounds, as 0-d arrays (the same floats).
_UNIT_BOUNDS = (np.array(-1.0), np.array(1.0))

#: The numpy backend keeps the proximity graph's ``ends_distance`` workspaces of this many batch sizes (the edge
#: count changes every step, within a few sizes at small N); a new size beyond them starts the set again.
WORKSPACES_KEPT = 32


class NumbaBackend:
    """Fused-kernel backend (``kernels``): the same results in two compiled calls per step."""

    first_clear = staticmethod(kernels.first_clear)
    clipped = staticmethod(kernels.clipped)

    @staticmethod
    def diameter_exceeds(position, theta, half_lengths, threshold: float, edge_d, max_pair_distance) -> bool:
        """``metrics.diameter_exceeds`` with its O(N) bound tests in one compiled call (``kernels.diameter_bounds``)."""
        if edge_d is not None:
            return bool(len(edge_d) and edge_d.max() > threshold)
        found = kernels.diameter_bounds(position, theta, half_lengths, threshold)
        return bool(found) if found >= 0 else bool(max_pair_distance() > threshold)

    def __init__(self, cfg: BarSwarmConfig, layout: ObservationLayout, extra: int = 0):
        self.cfg, self.layout = cfg, layout
        self.width = layout.size + extra  # the observation rows: the layout's, then ``extra`` scenario columns
        self.h = np.ascontiguousarray(cfg.half_lengths)
        self.mode = kernels.CONSENSUS_CODES[cfg.consensus]
        self._static = self._fixed = None
        self._params = kernels.refresh_params(
            KERNEL_COLUMNS, layout.n_slots, self.mode, layout.kernel_fields, cfg.attraction, cfg.repulsion,
            *barrier_of(cfg), cfg.consensus_gain,
        )  # fmt: skip
        self._edge_buffers = edge_buffers(EDGES_PER_BAR * cfg.n_bars)
        self._n, self._obs_shape = cfg.n_bars, (cfg.n_bars, self.width)  # the snapshot's array sizes, once

    def _proximity_snapshot(self, state) -> Snapshot:
        """The proximity graph's snapshot, with the aggregation record's bound test: ``kernels.proximity_refresh``
        into edge buffers kept here (grown to the candidates' count when short; ``edges`` a copy, ``edge_d`` a
        view of a new array: the snapshot keeps them)."""
        cfg, bufs, n = self.cfg, self._edge_buffers, self.cfg.n_bars
        theta, shares = np.empty(n), np.empty(n)
        obs = np.empty((n, self.width), dtype=np.float32)
        radius, threshold = cfg.interaction_radius, cfg.aggregation_diameter
        d = np.empty(len(bufs[0]))
        m, total, widest, bound = kernels.proximity_refresh(
            state, self.h, *self._params, radius, threshold, *bufs, theta, d, shares, obs
        )
        if m < 0:
            self._edge_buffers = bufs = edge_buffers(2 * -m)
            d = np.empty(len(bufs[0]))
            m, total, widest, bound = kernels.proximity_refresh(
                state, self.h, *self._params, radius, threshold, *bufs, theta, d, shares, obs
            )
        return Snapshot(theta, bufs[2][:m].copy(), d[:m], shares, float(total), obs, widest, bound)

    def commands(self, act: np.ndarray, state: np.ndarray, write: np.ndarray) -> bool:
        return kernels.world_commands(act, state, KERNEL_COLUMNS, self.cfg.max_speed, self.cfg.max_turn_rate, write)

    def snapshot(self, state, static_edges) -> Snapshot:
        if static_edges is None:  # proximity: grid candidates, exact distance, keep those within range
            return self._proximity_snapshot(state)
        if self._static is not static_edges:  # a fixed graph: its ends as contiguous columns and its size, once
            self._static = static_edges
            ends = (np.ascontiguousarray(static_edges[:, 0]), np.ascontiguousarray(static_edges[:, 1]))
            self._fixed = (*ends, len(static_edges))
        ei, ej, n_edges = self._fixed
        n, (ints, floats) = self._n, self._params
        theta, d, shares = np.empty(n), np.empty(n_edges), np.empty(n)
        obs = np.empty(self._obs_shape, _FLOAT32)
        total, widest = kernels.refresh(state, self.h, ei, ej, ints, floats, theta, d, shares, obs)
        return Snapshot(theta, static_edges, d, shares, total, obs, widest)  # (numba returns J as a Python float)


#: The observations' dtype, read as a module global on the step's path (not numpy's attribute).
_FLOAT32 = np.float32
#: Proximity edges per bar the numba backend's edge buffers first hold (they grow when a step has more).
EDGES_PER_BAR = 8


def edge_buffers(capacity: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty (capacity,), (capacity,) and (capacity, 2) int64 buffers for ``kernels.proximity_edges``."""
    return np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty((capacity, 2), np.int64)


def backend_name() -> str:
    """``"numba"`` when available (unless BARSWARM_BACKEND=numpy), else ``"numpy"``: what ``make_backend`` builds."""
    choice = os.environ.get(BACKEND_ENV_VAR, "auto")
    if choice not in ("auto", "numpy", "numba"):
        raise ValueError(f"{BACKEND_ENV_VAR}={choice!r} is invalid: must be auto, numpy or numba")
    if choice == "numba" and not kernels.AVAILABLE:
        raise ValueError(f'{BACKEND_ENV_VAR}=numba but numba is not installed: pip install "barswarm[fast]"')
    return "numba" if kernels.AVAILABLE and choice != "numpy" else "numpy"


def make_backend(cfg: BarSwarmConfig, layout: ObservationLayout, extra: int = 0):
    """The numba backend when available (unless BARSWARM_BACKEND=numpy), else numpy.

    Its snapshots' observations have ``layout.size + extra`` columns: ``extra`` zeros after the layout's
    for the scenario's block, which the env writes in place.
    """
    kind = NumbaBackend if backend_name() == "numba" else NumpyBackend
    return kind(cfg, layout, extra)


#: Pairs measured per block by ``pair_distances`` and ``pair_distance_extremes``: segment_closest
#: keeps about 40 float64 temporaries per pair, so a block peaks near 2**16 * 320 B = 21 MB.
#: A memory bound, not a setting: the distances do not depend on it.
PAIR_BLOCK = 2**16


def pair_distances(pos, u, h, i, j, block: int = PAIR_BLOCK) -> np.ndarray:
    """Segment distance of each listed pair (i[k], j[k]), ``block`` pairs at a time (same values as in one go).

    ``segment_closest``'s distances, through ``ends_distance`` on the pairs' columns of ``bar_ends``.
    """
    ends = bar_ends(pos.T, u.T, h)
    if len(i) <= block:
        return ends_distance(ends, PairPlan(i, j, len(h)))
    out = np.empty(len(i))
    for s in range(0, len(i), block):
        out[s : s + block] = ends_distance(ends, PairPlan(i[s : s + block], j[s : s + block], len(h)))
    return out


def all_pair_distances(state, theta, cfg: BarSwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """(pairs (P, 2), d (P,)) for every pair of bars, all at once: memory O(N^2) (``distance_matrix``)."""
    pairs = complete_edges(cfg.n_bars)
    h = cfg.half_lengths
    u = unit(theta)
    i, j = pairs.T
    return pairs, segment_closest(state[i, :2], u[i], h[i], state[j, :2], u[j], h[j])[0]


def pair_distance_extremes(state, theta, cfg: BarSwarmConfig, block: int = PAIR_BLOCK) -> tuple[float, float]:
    """(min, max) segment distance over every pair of bars, without holding all N(N-1)/2 pairs.

    The same values as ``all_pair_distances(...)[1].min()`` / ``.max()`` (each pair's distance
    is computed by the same elementwise ``segment_closest``). Rows i are taken in blocks of
    about ``block`` pairs (i, j > i): memory O(max(N, block)), time O(N^2).
    """
    n = cfg.n_bars
    h = cfg.half_lengths
    pos = state[:, :2]
    u = unit(theta)
    rows_per_block = max(1, block // max(n - 1, 1))
    lo, hi = np.inf, -np.inf
    for first in range(0, n - 1, rows_per_block):
        rows = np.arange(first, min(first + rows_per_block, n - 1))
        counts = n - 1 - rows  # partners j > i of each row
        i = np.repeat(rows, counts)
        j = np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(rows + 1, counts)
        d = pair_distances(pos, u, h, i, j)
        lo, hi = np.minimum(lo, d.min()), np.maximum(hi, d.max())  # NaN propagates, as in .min()
    return float(lo), float(hi)
