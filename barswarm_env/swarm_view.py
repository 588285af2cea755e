"""The swarm's current step: the record the env writes, and the read-only view everyone else reads.

``SwarmRecord`` holds what the env's ``reset``/``step`` leave behind (world, state, derived
quantities, contact counts, episode counters); only the env writes it. ``SwarmView`` wraps
one record and is what scenarios (``Scenario.update``, ``observation_block``, ``reward``,
``metrics``), the metrics and the renderer are handed: its properties expose the current
arrays read-only (writing into one raises ``ValueError``) and compute the rest on demand,
once per step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import graph
from .columns import ANGLE, OMEGA, VX
from .snapshot import Snapshot, all_pair_distances, pair_distance_extremes

if TYPE_CHECKING:
    from .config import BarSwarmConfig
    from .physics import World
    from .scenarios.statics import StaticBodies


def read_only(array: np.ndarray) -> np.ndarray:
    """A view of ``array`` that cannot be written through."""
    view = array.view()
    view.setflags(write=False)
    return view


class SwarmRecord:
    """What the last ``reset``/``step`` left, written only by the env (plain attributes).

    ``world`` the physics, ``state`` its (N, 6) rows (x, y, angle, vx, vy, omega), ``snap``
    the step's derived quantities (``snapshot.Snapshot``) and ``previous`` those before the
    step (None after reset), ``body_state`` the embodiment's per-step state, ``statics`` the
    episode's static bodies; ``new_contacts`` / ``new_static_contacts`` (N,) int64 the step's
    new contacts and ``contact_events`` / ``static_events`` their counts; the episode's
    ``cycle``, ``collisions``, ``static_collisions``, ``steps_in_contact``,
    ``last_spread_cycle`` (the last cycle the swarm was wider than ``aggregation_diameter``)
    and ``failed`` (N,) bool.
    """

    __slots__ = (
        "world", "state", "snap", "previous", "body_state", "statics", "new_contacts", "new_static_contacts",
        "contact_events", "static_events", "cycle", "collisions", "static_collisions", "steps_in_contact",
        "last_spread_cycle", "failed",
    )  # fmt: skip

    def __init__(self, n_bars: int):
        self.begin(None, None, np.zeros(n_bars, dtype=np.int64), np.zeros(n_bars, dtype=bool))

    def begin(self, world: World | None, statics: StaticBodies | None, no_contacts: np.ndarray, failed: np.ndarray):
        """A new episode in ``world``: no contacts yet (``no_contacts`` zeros), every counter 0."""
        self.world, self.statics = world, statics
        self.state: np.ndarray | None = None
        self.snap: Snapshot | None = None
        self.previous: Snapshot | None = None
        self.body_state: Any = None
        self.new_contacts = self.new_static_contacts = no_contacts
        self.contact_events = self.static_events = 0
        self.cycle = self.collisions = self.static_collisions = self.steps_in_contact = 0
        self.last_spread_cycle: int | None = None
        self.failed = failed

    def count_contacts(self, world: World, no_contacts: np.ndarray) -> None:
        """The step's new contacts between agents and, apart, with static bodies (``no_contacts``: none)."""
        events, statics = world.step_events, world.static_events
        if events:
            self.contact_events = len(events)
            self.collisions += len(events)
            self.steps_in_contact += 1
            self.new_contacts = np.bincount(np.array(events).ravel(), minlength=len(no_contacts))
        else:  # most steps: nothing to count (no len, bincount or copy)
            self.contact_events = 0
            self.steps_in_contact += bool(world.touching)
            self.new_contacts = no_contacts
        if statics:
            self.static_events = len(statics)
            self.new_static_contacts = np.bincount(np.array(statics)[:, 0], minlength=len(no_contacts))
            self.static_collisions += len(statics)
            statics.clear()
        else:
            self.static_events = 0
            self.new_static_contacts = no_contacts


class SwarmView:
    """Read-only view of a swarm's current step (``SwarmRecord``): arrays, contacts, episode counters.

    Arrays are read-only views of the step's own (``poses``, ``distance_matrix`` and
    ``adjacency`` are new arrays); every pair's distance is computed once per step, on demand.
    """

    __slots__ = ("config", "half_lengths", "_record", "_pairs", "_extremes")

    def __init__(self, config: BarSwarmConfig, record: SwarmRecord):
        self.config = config
        self.half_lengths = read_only(np.asarray(config.half_lengths, dtype=float))
        self._record = record
        self._pairs: tuple[Snapshot, tuple[np.ndarray, np.ndarray]] | None = None
        self._extremes: tuple[Snapshot, tuple[float, float]] | None = None

    # ------------------------------------------------------------ the bars
    @property
    def n_bars(self) -> int:
        return self.config.n_bars

    @property
    def state(self) -> np.ndarray:
        """(N, 6) world rows (x, y, angle, vx, vy, omega), angle unwrapped (``columns`` names them)."""
        return read_only(self._record.state)

    @property
    def position(self) -> np.ndarray:
        """(N, 2) midpoints (m)."""
        return read_only(self._record.state[:, :2])

    @property
    def body_angle(self) -> np.ndarray:
        """(N,) physical (unwrapped) angles: the frames of actions and observations."""
        return read_only(self._record.state[:, ANGLE])

    @property
    def theta(self) -> np.ndarray:
        """(N,) orientations wrapped to (-pi/2, pi/2], as in the paper."""
        return read_only(self._record.snap.theta)

    @property
    def velocity(self) -> np.ndarray:
        """(N, 3) world-frame (vx, vy, omega)."""
        return read_only(self._record.state[:, VX : OMEGA + 1])

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) of (x, y, theta), theta wrapped to (-pi/2, pi/2] (a new array)."""
        record = self._record
        return np.column_stack((record.state[:, :2], record.snap.theta))

    @property
    def body_state(self) -> Any:
        """The embodiment's per-step state (unicycle: the (2N, 6) robot axle states; bar: None)."""
        return self._record.body_state

    # --------------------------------------------------- graph and potential
    @property
    def edges(self) -> np.ndarray:
        """(E, 2) interaction-graph edges i < j."""
        return read_only(self._record.snap.edges)

    @property
    def edge_distances(self) -> np.ndarray:
        """(E,) segment distance of each edge (m)."""
        return read_only(self._record.snap.edge_d)

    @property
    def adjacency(self) -> np.ndarray:
        """(N, N) symmetric 0/1 adjacency matrix of the interaction graph (a new array)."""
        return graph.adjacency(self.config.n_bars, self._record.snap.edges)

    @property
    def shares(self) -> np.ndarray:
        """(N,) each bar's share J_i of the Lyapunov potential (half of every edge term it is in)."""
        return read_only(self._record.snap.shares)

    @property
    def lyapunov(self) -> float:
        """J now."""
        return self._record.snap.lyapunov

    @property
    def previous_shares(self) -> np.ndarray | None:
        """(N,) the shares before this step (None after reset)."""
        previous = self._record.previous
        return None if previous is None else read_only(previous.shares)

    @property
    def previous_lyapunov(self) -> float | None:
        """J before this step (None after reset)."""
        previous = self._record.previous
        return None if previous is None else previous.lyapunov

    def share_drop(self) -> np.ndarray:
        """(N,) the decrease of each bar's share of J over the last step (a new array; needs a step)."""
        record = self._record
        return record.previous.shares - record.snap.shares

    def pair_distances(self) -> tuple[np.ndarray, np.ndarray]:
        """(pairs (P, 2), d (P,)) over every pair of bars, once per step (memory O(N^2))."""
        snap = self._record.snap
        if self._pairs is None or self._pairs[0] is not snap:
            if self.config.topology == "complete":
                pairs = (snap.edges, snap.edge_d)
            else:
                pairs = all_pair_distances(self._record.state, snap.theta, self.config)
            self._pairs = (snap, pairs)
        return self._pairs[1]

    def pair_extremes(self) -> tuple[float, float]:
        """(min, max) segment distance over every pair of bars, once per step, in O(N) memory."""
        snap = self._record.snap
        if self._extremes is None or self._extremes[0] is not snap:
            if self.config.topology == "complete":
                extremes = (float(snap.edge_d.min()), float(snap.edge_d.max()))
            else:
                extremes = pair_distance_extremes(self._record.state, snap.theta, self.config)
            self._extremes = (snap, extremes)
        return self._extremes[1]

    @property
    def distance_matrix(self) -> np.ndarray:
        """(N, N) segment distance of every pair of bars, 0 on the diagonal (a new array)."""
        n = self.config.n_bars
        out = np.zeros((n, n))
        pairs, d = self.pair_distances()
        out[pairs[:, 0], pairs[:, 1]] = out[pairs[:, 1], pairs[:, 0]] = d
        return out

    # ------------------------------------------------------------ contacts
    @property
    def new_contacts(self) -> np.ndarray:
        """(N,) int64 new contacts of each agent with another agent in the last step (0 after reset)."""
        return read_only(self._record.new_contacts)

    @property
    def contact_events(self) -> int:
        """Number of new agent-agent contacts in the last step (each counted once, not per agent)."""
        return self._record.contact_events

    @property
    def new_static_contacts(self) -> np.ndarray:
        """(N,) int64 new contacts of each agent with a static body in the last step (0 after reset)."""
        return read_only(self._record.new_static_contacts)

    @property
    def static_events(self) -> int:
        """Number of new agent-static contacts in the last step."""
        return self._record.static_events

    @property
    def touching(self) -> np.ndarray:
        """(N,) bool: the bar is in contact with another bar now (a new array)."""
        flags = np.zeros(self.config.n_bars, dtype=bool)
        for i, j in self._record.world.touching:
            flags[i] = flags[j] = True
        return flags

    @property
    def in_contact(self) -> bool:
        """Whether any two bars are in contact now."""
        return bool(self._record.world.touching)

    @property
    def touching_static(self) -> np.ndarray:
        """(N,) bool: the agent is in contact with a static body now (a new array)."""
        flags = np.zeros(self.config.n_bars, dtype=bool)
        for agent, _ in self._record.world.touching_static:
            flags[agent] = True
        return flags

    @property
    def statics(self) -> StaticBodies:
        """The episode's static bodies (``scenarios.StaticBodies``; empty for the plain scenarios)."""
        return self._record.statics

    # ------------------------------------------------------------- episode
    @property
    def cycle(self) -> int:
        """Steps taken since reset."""
        return self._record.cycle

    @property
    def time(self) -> float:
        """Simulated time since reset (s)."""
        return self._record.cycle * self.config.dt

    @property
    def collisions(self) -> int:
        """New agent-agent contacts since reset."""
        return self._record.collisions

    @property
    def static_collisions(self) -> int:
        """New agent-static contacts since reset."""
        return self._record.static_collisions

    @property
    def steps_in_contact(self) -> int:
        """Steps since reset that had an agent-agent contact."""
        return self._record.steps_in_contact

    @property
    def time_to_aggregate(self) -> float:
        """First time from which the diameter has stayed at or below ``aggregation_diameter`` (inf while above)."""
        record = self._record
        if record.last_spread_cycle is None:
            return 0.0
        first = record.last_spread_cycle + 1
        return float("inf") if first > record.cycle else first * self.config.dt

    @property
    def failed(self) -> np.ndarray:
        """(N,) bool: the bar has failed (held still, out of the env's ``agents``)."""
        return read_only(self._record.failed)
