"""Read-only views of a barswarm env's swarm: poses, distances, graph, contacts, metrics.

``SwarmViews`` is a mixin of ``BarSwarmParallelEnv``: everything here reads the state
that the env's ``reset``/``step`` left (``_state``, ``_snap``, ``_world``, the episode's
counters) and changes none of it except per-step caches (``_all_pairs``, ``_extremes``).
Each public view raises ``barswarm_env.ResetNeeded`` before the first reset.
"""

from __future__ import annotations

import numpy as np

from . import embodiments, graph
from .columns import ANGLE, OMEGA, VX
from .failures import failure_metrics
from .metrics import cohesion_bound, nematic_order, polar_order
from .observations import build_state
from .snapshot import all_pair_distances, pair_distance_extremes


class SwarmViews:
    """Poses, velocities, distances, graph, contacts, embodiment extras and ``swarm_metrics()``."""

    def _pair_distances(self) -> tuple[np.ndarray, np.ndarray]:
        """Every pair's segment distance, computed on demand once per step."""
        if self._all_pairs is None:
            if self.config.topology == "complete":
                self._all_pairs = (self._snap.edges, self._snap.edge_d)
            else:
                self._all_pairs = all_pair_distances(self._state, self._snap.theta, self.config)
        return self._all_pairs

    def _pair_extremes(self) -> tuple[float, float]:
        """(min, max) segment distance over every pair of bars, once per step, in O(N) memory."""
        if self._extremes is None:
            if self.config.topology == "complete":
                d = self._snap.edge_d
                self._extremes = (float(d.min()), float(d.max()))
            else:
                self._extremes = pair_distance_extremes(self._state, self._snap.theta, self.config)
        return self._extremes

    def state(self) -> np.ndarray:
        self._require_reset("state()")
        st = self._state
        return build_state(st[:, :2], self._snap.theta, st[:, VX : OMEGA + 1], self._h)

    # ---------------------------------------------------------------- extras
    @property
    def poses(self) -> np.ndarray:
        """(N, 3) of (x, y, theta), theta wrapped to (-pi/2, pi/2] as in the paper."""
        self._require_reset("poses")
        return np.column_stack((self._state[:, :2], self._snap.theta))

    @property
    def body_angles(self) -> np.ndarray:
        """(N,) physical (unwrapped) angle of every bar: the frame of its actions and observations."""
        self._require_reset("body_angles")
        return self._state[:, ANGLE].copy()

    @property
    def distance_matrix(self) -> np.ndarray:
        """(N, N) segment distance of every pair of bars (0 on the diagonal)."""
        self._require_reset("distance_matrix")
        n = self.config.n_bars
        out = np.zeros((n, n))
        pairs, d = self._pair_distances()
        out[pairs[:, 0], pairs[:, 1]] = out[pairs[:, 1], pairs[:, 0]] = d
        return out

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) world-frame (vx, vy, omega) of every bar."""
        self._require_reset("velocities")
        return self._state[:, VX : OMEGA + 1].copy()

    @property
    def edges(self) -> np.ndarray:
        """Current interaction-graph edges, (E, 2) pairs i < j."""
        self._require_reset("edges")
        return self._snap.edges.copy()

    @property
    def adjacency(self) -> np.ndarray:
        """Current (N, N) symmetric 0/1 adjacency matrix of the interaction graph."""
        self._require_reset("adjacency")
        return graph.adjacency(self.config.n_bars, self._snap.edges)

    @property
    def embodiment(self):
        """The ``barswarm_env.embodiments`` plug-in of this env's body (``config.embodiment``)."""
        return self._embodiment

    @property
    def body_state(self):
        """The embodiment's per-step state (unicycle: the (2N, 6) robot axle states; bar: None)."""
        self._require_reset("body_state")
        return self._body_state

    def __getattr__(self, name: str):
        """The embodiment's extras (``Embodiment.extras``), e.g. ``robot_poses`` of unicycles."""
        if hasattr(type(self), name):  # a property that raised AttributeError (ResetNeeded): raise that again
            return object.__getattribute__(self, name)
        emb = self.__dict__.get("_embodiment")
        extra = None if emb is None or name.startswith("_") else emb.extras.get(name)
        if extra is None:
            owners = [] if name.startswith("_") else embodiments.providing(name)
            if owners and emb is not None:
                raise AttributeError(f"{name} exists only with embodiment={owners[0]!r} (this env: {emb.name!r})")
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self._require_reset(name)
        return extra(self._body_state, self.config)

    @property
    def touching(self) -> np.ndarray:
        """(N,) bool: bar is in contact with another bar now."""
        self._require_reset("touching")
        flags = np.zeros(self.config.n_bars, dtype=bool)
        for i, j in self._world.touching:
            flags[i] = flags[j] = True
        return flags

    def swarm_metrics(self) -> dict[str, float]:
        """Metrics of the current state (see ``barswarm_env.metrics``); a pure read.

        ``time_to_aggregate`` is the first time from which the diameter has stayed at
        or below ``aggregation_diameter`` (inf while it is above): every step records
        whether the swarm was spread wider, so the value does not depend on how often
        this method is called.
        """
        self._require_reset("swarm_metrics()")
        cfg, snap = self.config, self._snap
        min_distance, diameter = self._pair_extremes()
        bound = cohesion_bound(cfg.n_bars, cfg)
        rate = np.nan if self._prev_j is None else (snap.lyapunov - self._prev_j) / cfg.dt
        metrics = {
            "time": self._cycle * cfg.dt,
            "lyapunov": snap.lyapunov,
            "lyapunov_rate": float(rate),
            "diameter": diameter,
            "min_distance": min_distance,
            "mean_neighbor_distance": float(snap.edge_d.mean()) if len(snap.edge_d) else np.nan,
            "collisions": int(self._collisions),
            "static_collisions": int(self._static_collisions),
            "steps_in_contact": int(self._steps_in_contact),
            "in_contact": bool(self._world.touching),
            "polar_order": polar_order(snap.theta),
            "nematic_order": nematic_order(snap.theta),
            "cohesion_bound": bound,
            "cohesion_holds": diameter <= bound,
            "time_to_aggregate": self._time_to_aggregate(),
        }
        metrics.update(self._embodiment.metrics(self._body_state, cfg))
        metrics.update(self._scenario.metrics(self._state, snap.theta))  # scenario plug-in
        if self._failures is not None:  # failed bars: how many, and whether the live ones aggregate
            metrics.update(failure_metrics(self._failed, self._state, snap.theta, cfg))
        return metrics

    @property
    def failed_bars_possible(self) -> bool:
        """True if bars can fail in this env's episodes (``failure_step`` or ``failure_rate`` set)."""
        return self._failures is not None

    @property
    def failed(self) -> np.ndarray:
        """(N,) bool: the bar has failed (``failure_step``, ``failure_rate``): held still, out of ``agents``."""
        self._require_reset("failed")
        return self._failed.copy()

    def _record_spread(self) -> None:
        """Note the cycle if the swarm's diameter now exceeds ``aggregation_diameter`` (for time_to_aggregate)."""
        cfg, snap = self.config, self._snap
        edge_d = snap.edge_d if cfg.topology == "complete" else None
        pos = self._state[:, :2]
        widest = lambda: self._pair_extremes()[1]  # noqa: E731  (only called when the bounds cannot decide)
        if self._backend.diameter_exceeds(pos, snap.theta, self._h, cfg.aggregation_diameter, edge_d, widest):
            self._last_spread_cycle = self._cycle

    def _time_to_aggregate(self) -> float:
        if self._last_spread_cycle is None:
            return 0.0
        first = self._last_spread_cycle + 1
        return float("inf") if first > self._cycle else first * self.config.dt


    # ---- scenario plug-in: static contacts ----
    @property
    def new_static_contacts(self) -> np.ndarray:
        """(N,) new contacts of each agent with a static body in the last step (0 after reset)."""
        self._require_reset("new_static_contacts")
        return self._new_static.copy()

    @property
    def touching_static(self) -> np.ndarray:
        """(N,) bool: agent is in contact with a static body now."""
        self._require_reset("touching_static")
        flags = np.zeros(self.config.n_bars, dtype=bool)
        for agent, _ in self._world.touching_static:
            flags[agent] = True
        return flags

    @property
    def scenario(self):
        """The scenario object (``barswarm_env.scenarios.Scenario``): its static bodies are ``scenario.statics``."""
        return self._scenario
