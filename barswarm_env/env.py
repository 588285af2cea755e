"""BarSwarmParallelEnv: the PettingZoo env, glue between config, physics, derived quantities and the scenario.

Most of its length is the env class docstring, the environment's spec (spaces, observation
table, reward, episode end, arguments, version), which the tests parse.

A step reads: commands (actuation, failures, the embodiment's command buffer) -> physics
(``World.advance``) -> derived quantities (``snapshot``: graph, distances, J shares, the
layout's observations; contacts and episode counters, in a ``SwarmRecord``) -> scenario
(``Scenario.update``, ``observation_block``, ``reward``, given the read-only ``SwarmView``).
"""

from __future__ import annotations

import copy
import numbers

import gymnasium
import numpy as np
from gymnasium.utils import EzPickle, seeding
from pettingzoo import ParallelEnv

from . import embodiments, graph
from .actions import (
    ACTION_HIGH,
    ACTION_LOW,
    action_array,
    agent_lookup,
    raise_not_finite,
    stack_actions,
    warn_out_of_bounds,
)
from .actuation import ActuationModel
from .capacity import check_fits
from .columns import OMEGA, VX
from .config import BarSwarmConfig
from .construction import build_config
from .embodiments.base import Embodiment
from .errors import ResetNeeded
from .failures import FailureModel, failure_metrics
from .observations import build_state, state_space
from .scenarios.base import Scenario
from .scenarios.registry import make_scenario
from .sensing import SensingModel
from .snapshot import make_backend
from .swarm_view import SwarmRecord, SwarmView

VERSION = 0
#: The infos entry of an agent without new contacts; ``step`` hands each agent its own copy.
_NO_CONTACT_INFO = {"new_contacts": 0, "new_static_contacts": 0}


def _viewed(name: str, source: str | None = None, copy: bool = False) -> property:
    """An env property reading ``SwarmView.<source>`` (default ``name``) of the current step, a copy if asked.

    Before the first reset it raises ``ResetNeeded``.
    """
    source = source or name

    def get(env):
        env._require_reset(name)
        value = getattr(env._view, source)
        return value.copy() if copy else value

    return property(get, doc=getattr(SwarmView, source).__doc__)


class BarSwarmParallelEnv(ParallelEnv, EzPickle):
    """Swarm of bar-shaped agents that should aggregate without colliding (barswarm_v0).

    Each agent ``bar_k`` is a rigid bar (a segment of half length h_k and
    half thickness ``bar_radius``) simulated with pymunk in a top-down world,
    after Carpio et al., "A Distributed Swarm Aggregation Algorithm for Bar
    Shaped Multi-Agent Systems" (docs/paper-departures.md lists the corrections used).

    **Agents**: ``bar_0`` ... ``bar_{N-1}``, all alive until truncation (unless failures are on).

    **Action space** (per agent): ``Box(-1, 1, (3,), float32)`` =
    (forward, sideways, turn) in the bar's own frame (x along the bar towards
    end B), scaled by ``max_speed`` (m/s) and ``max_turn_rate`` (rad/s). The
    command is turned into a world velocity at the start of the control period
    and tracked by bounded-force actuators for ``substeps`` physics steps of
    ``dt / substeps`` s. An action must be an array of real numbers (integer
    or floating dtype); bool, complex, string, datetime, object and masked
    arrays raise ``TypeError``. Finite out-of-range values are clipped to
    [-1, 1] by ``step``, ``step_array`` and the AEC ``barswarm_v0.env()`` alike,
    with one ``ActionOutOfBoundsWarning`` per episode (the first clipped action);
    NaN/inf, wrong shapes, and missing or unknown agents raise ``ValueError``.
    With ``embodiment="unicycle"`` it is ``Box(-1, 1, (4,), float32)`` =
    (q_A, w_A, q_B, w_B): linear and angular speed of the robot at end A, then
    of the robot at end B, scaled by ``robot_max_speed`` and
    ``robot_max_turn_rate``.

    **Observation space** (per agent): ``Box(float32)`` of size
    ``4 + 7 * n_slots``, ``n_slots = min(observed_neighbors, N - 1)``,
    in the agent's own frame:

    ==================  =====  ===============================================
    slice               size   content
    ==================  =====  ===============================================
    own_velocity        3      (v_forward, v_side) m/s, omega rad/s
    own_half_length     1      h_i (m)
    neighbors           7 * K  K slots, nearest graph neighbour first, each:
      rel_position      2      p_j - p_i in i's frame (m)
      rel_orientation   2      (sin, cos)(theta_j - theta_i), wrapped thetas
      distance          1      exact segment distance d_ij (m)
      half_length       1      h_j (m)
      present           1      1 for a neighbour, 0 for an empty or missed slot (zeros)
    ==================  =====  ===============================================

    With ``embodiment="unicycle"`` the own block grows to 12 and the neighbour
    slots follow it (size ``12 + 7 * n_slots``):

    ==================  =====  ===============================================
    robot slice         size   content
    ==================  =====  ===============================================
    robot_heading       4      (sin, cos)(phi_A - angle), then robot B's
    robot_offset        4      control point - bar end, A then B, bar frame (m)
    ==================  =====  ===============================================

    Use ``env.unwrapped.obs_layout`` and ``barswarm_env.NEIGHBOR`` to slice.
    ``state()`` is the global state, 8 floats per bar in the world frame:
    (x, y, sin theta, cos theta, vx, vy, omega, h).

    **Reward** (``reward="potential"``): agent i is paid the decrease since the
    last step of its share J_i of the Lyapunov potential (half of every edge
    term it is in; shares sum to J), times ``reward_scale``, minus
    ``collision_penalty`` per new contact it took part in (with another agent or,
    counted apart, with a static body of the scenario). An episode's return
    therefore telescopes to the drop of its share of J. This is the base
    scenario's ``Scenario.reward``; a scenario may add terms (the orchard's trunk
    barrier and goal). ``reward="global"`` pays every agent the mean of those rewards.

    J = sum over graph edges [a d^2/2 + b/d + k_c phi(theta_i - theta_j)],
    phi = 1 - cos (consensus "paper"), (1 - cos 2x)/4 ("nematic"), 0 ("none").

    **Episode end**: every agent is truncated after ``max_cycles`` steps; with failed
    bars on (``failure_step``, ``failure_rate``) a bar that fails is terminated then.

    **Arguments**: ``render_mode`` (None, "human", "rgb_array"), an optional
    ``config`` (``BarSwarmConfig``), and any ``BarSwarmConfig`` field as a
    keyword (overriding the fields ``config`` was given; the scenario preset
    fills the rest, see ``BarSwarmConfig``). ``reset(seed, options={"poses": (N, 3)})``
    starts from given poses; every reset builds a new world, so the same seed gives
    the same episode whatever ran before, and a rejected reset changes nothing.
    Imperfect robots (docs/imperfections.md; every default is perfect, 0 or off):
    sensing noise ``sensing_position_noise``, ``sensing_orientation_noise`` (the slot's
    distance recomputed from the noisy pose), ``sensing_velocity_noise``,
    ``sensing_turn_rate_noise``; lost neighbours ``sensing_drop_probability``,
    ``sensing_range``; latency ``observation_delay``, ``observation_delay_random``;
    actuation ``command_delay``, ``actuation_gain_noise``, ``actuation_noise`` and, for
    unicycles, ``wheel_slip``; failed bars ``failure_step``, ``failure_count``, ``failure_rate``
    (held still, terminated and removed from ``agents``). All drawn from the env's generator:
    a seed fixes the episode.

    **Infos**: ``{"new_contacts": int, "new_static_contacts": int}`` per agent, from ``reset``
    (0) and ``step``: new contacts with other agents, and (apart) with the scenario's static
    bodies (walls, trunks), each penalised by ``collision_penalty``.
    Anything called before the first ``reset`` raises ``barswarm_env.ResetNeeded``.

    **Extras**: ``poses`` (N, 3) with theta in (-pi/2, pi/2], ``body_angles``,
    ``velocities``, ``adjacency``, ``edges``, ``distance_matrix``, ``touching``,
    ``swarm_metrics()`` (the scenario's ``metrics``, then the embodiment's and the failed
    bars'), ``swarm`` (the read-only ``SwarmView`` of the current step that scenarios are
    handed), ``config``, ``step_array(actions)`` (``step`` on an
    (N, action size) array, returning arrays: for batched adapters), ``embodiment``
    (the ``barswarm_env.embodiments`` plug-in) and ``body_state``, plus the
    embodiment's extras; unicycle: ``robot_positions`` (N, 2, 2), ``robot_poses``
    (N, 2, 3); scenario plug-in (docs/extending-scenarios.md): ``scenario`` (its static
    bodies: ``scenario.statics``), ``scenario_slices`` (named slices of the scenario's
    observation block, appended after the layout above; empty for the plain scenarios),
    ``touching_static`` (N,) and ``new_static_contacts`` (N,) of the last step. Pickle and
    ``copy.deepcopy`` continue an episode
    bit for bit (the episode is replayed from its reset).

    **Version history**: v0, first release (bar and unicycle embodiments).
    """

    metadata = {
        "name": f"barswarm_v{VERSION}",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(self, render_mode: str | None = None, config: BarSwarmConfig | None = None, **kwargs):
        EzPickle.__init__(self, render_mode=render_mode, config=config, **kwargs)
        self.config = build_config(config, **kwargs)
        check_fits(self.config)  # the memory one step needs must fit, before anything is allocated per bar
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is invalid: must be None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        cfg = self.config
        self.possible_agents = [f"bar_{k}" for k in range(cfg.n_bars)]
        self._index = {a: k for k, a in enumerate(self.possible_agents)}
        self._lookup = agent_lookup(self.possible_agents)  # step's actions of every bar, in one call
        self.agents: list[str] = []
        self._embodiment = embodiments.get(cfg.embodiment)
        self.obs_layout = self._embodiment.observation_layout(cfg.n_slots)
        self._observation_space = self.obs_layout.space()
        self._action_size = self._embodiment.action_size
        self._action_space = gymnasium.spaces.Box(-1.0, 1.0, (self._action_size,), dtype=np.float32)
        self.state_space = state_space(cfg.n_bars)
        self._h = cfg.half_lengths
        self._episode = None
        self._renderer = None
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self._static_edges = None
        self._scenario = make_scenario(cfg)  # the task: observation block, reward, metrics (barswarm_env/scenarios)
        # the snapshots' observations leave the scenario's block columns after the layout's, written in place
        self._backend = make_backend(cfg, self.obs_layout, self._scenario.observation_size)
        self.scenario_slices = self._scenario.observation_slices(self.obs_layout.size)
        # the scenario's per-step hooks, skipped when it keeps the base class's (no state, no block)
        kind = type(self._scenario)
        self._scenario_updates = kind.update is not Scenario.update
        self._scenario_block = kind.observation_block is not Scenario.observation_block or bool(
            self._scenario.observation_fields
        )
        self._complete = cfg.topology == "complete"
        # the embodiment's per-step observe, skipped when it keeps the base class's (no fields, no body state)
        self._embodiment_observes = type(self._embodiment).observe is not Embodiment.observe
        if self._scenario.observation_size > 0:
            low, high = self._scenario.observation_bounds()
            base = self._observation_space
            self._observation_space = gymnasium.spaces.Box(
                np.concatenate((base.low, low)), np.concatenate((base.high, high)), dtype=np.float32
            )
        self._no_contacts = np.zeros(cfg.n_bars, dtype=np.int64)
        self._no_contacts_list = self._no_contacts.tolist()
        self._n_bars = cfg.n_bars
        self._all_false = dict.fromkeys(self.possible_agents, False)  # the step's tables when nothing ends
        self._swarm = SwarmRecord(cfg.n_bars)
        self._view = SwarmView(cfg, self._swarm)
        # ---- imperfect sensing and actuation: None when perfect (the default), so nothing is drawn
        sensing = SensingModel(cfg, self.obs_layout, self._scenario)
        self._sensing = sensing if sensing.active else None
        actuation = ActuationModel(cfg, self._action_size, self._embodiment.slip_groups)
        self._actuation = actuation if actuation.active else None
        failures = FailureModel(cfg)  # failed bars (barswarm_env/failures.py): None when off
        self._failures = failures if failures.active else None
        self._newly_failed = np.zeros(cfg.n_bars, dtype=bool)

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._action_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise ValueError(f"unknown agent {agent!r}: agents are bar_0 ... bar_{self.config.n_bars - 1}")

    # ------------------------------------------------------------------- API
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode in a newly built world: the same seed gives the same episode whatever ran before.

        Everything is prepared on copies first, so a rejected reset (bad seed, bad poses,
        a spawn that does not fit) leaves the running episode, its generator and its
        record exactly as they were.
        """
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict such as {{'poses': array (N, 3)}}, got {options!r}")
        options = {} if options is None else dict(options)
        if seed is not None:
            rng, rng_seed = seeding.np_random(_checked_seed(seed))
        else:
            rng, rng_seed = copy.deepcopy(self.np_random), self.np_random_seed
        # What replays this episode bit for bit on unpickling (see __getstate__).
        episode = {
            "rng": copy.deepcopy(rng.bit_generator.state),
            "seed": rng_seed,
            "options": copy.deepcopy(options),
            "actions": [],
        }
        unknown = sorted(set(options) - {"poses"})
        statics = self._scenario.static_bodies(rng)  # none for the plain scenarios
        if "poses" in options:
            poses = self._scenario.validate_poses(options["poses"], statics)
        else:
            poses = self._scenario.sample_poses(rng, self._backend.first_clear, statics)
        static_edges = graph.static_edges(self.config, rng)
        world = self._embodiment.make_world(self.config)
        if len(statics):
            world.add_static_bodies(statics)
        world.set_poses(poses)
        if unknown:  # PettingZoo's api_test probes reset with an arbitrary option
            gymnasium.logger.warn(f"reset options {unknown} are ignored: the only option is 'poses'")
        # accepted: from here on nothing raises
        self.np_random, self.np_random_seed = rng, rng_seed
        self._episode, self._static_edges = episode, static_edges
        self._scenario.begin_episode(statics, poses)
        self._swarm.begin(world, statics, self._no_contacts, np.zeros(self.config.n_bars, dtype=bool))
        self.agents = list(self.possible_agents)
        self._clip_warned = False  # ActionOutOfBoundsWarning: once per episode
        if self._actuation is not None:
            self._actuation.begin()
        self._newly_failed = self._swarm.failed
        self._refresh(begin=True)
        if self.render_mode == "human":  # open the window now, not after the first step's physics
            self.render()
        obs = self._observations()
        infos = {a: _NO_CONTACT_INFO.copy() for a in self.agents}
        return obs, infos

    def step(self, actions):
        if self._episode is None:  # (the test inline: a call fewer per step)
            self._require_reset("step()")
        agents = self.agents
        if len(agents) < self._n_bars:  # failed bars (or the episode's end): only the live ones act
            return self._step_live(actions, agents)
        act = stack_actions(actions, agents, self._action_size, self._lookup)  # agents is possible_agents here
        if not self._clip_warned and self._backend.clipped(act, ACTION_LOW, ACTION_HIGH):
            self._clip_warned = warn_out_of_bounds(act, agents)
        obs, reward, new_contacts, truncated = self._advance(act)
        record = self._swarm
        # every bar acted: the tables are keyed by possible_agents, copies of the all-False one where they can be
        truncations = dict.fromkeys(agents, True) if truncated else self._all_false.copy()
        if self._failures is not None and self._newly_failed.any():  # bars fail only with the failure model on
            terminations = dict(zip(agents, self._newly_failed.tolist()))
        else:
            terminations = self._all_false.copy()
        if record.contact_events or record.static_events:
            statics = record.new_static_contacts.tolist() if record.static_events else self._no_contacts_list
            infos = {
                a: {"new_contacts": c, "new_static_contacts": s}
                for a, c, s in zip(agents, new_contacts.tolist(), statics)
            }
        else:  # no new contact: a copy each of the template (its bound copy read once, not per agent)
            copy = _NO_CONTACT_INFO.copy
            infos = {a: copy() for a in agents}
        return dict(zip(agents, obs)), dict(zip(agents, reward.tolist())), terminations, truncations, infos

    def _step_live(self, actions, agents: list[str]):
        """``step`` when bars failed (or none is live: raises): the failed bars' rows are 0, the tables the live's."""
        failed = self._swarm.failed
        if agents and isinstance(actions, dict):
            # failed bars: their actions are ignored (TorchRL's wrapper sends one for every agent of its group)
            actions = {a: v for a, v in actions.items() if not (a in self._index and failed[self._index[a]])}
        act = stack_actions(actions, agents, self._action_size)
        if not self._clip_warned and self._backend.clipped(act, ACTION_LOW, ACTION_HIGH):
            self._clip_warned = warn_out_of_bounds(act, agents)
        rows = np.flatnonzero(~failed)  # only the live ones act, the others' rows are 0
        act, live = np.zeros((self._n_bars, self._action_size)), act
        act[rows] = live
        obs, reward, new_contacts, truncated = self._advance(act)
        new_static = self._swarm.new_static_contacts
        obs, reward, new_contacts, new_static = obs[rows], reward[rows], new_contacts[rows], new_static[rows]
        newly = self._newly_failed[rows]
        truncations = dict.fromkeys(agents, truncated)
        terminations = dict(zip(agents, newly.tolist())) if newly.any() else dict.fromkeys(agents, False)
        infos = {
            a: {"new_contacts": c, "new_static_contacts": s}
            for a, c, s in zip(agents, new_contacts.tolist(), new_static.tolist())
        }
        return dict(zip(agents, obs)), dict(zip(agents, reward.tolist())), terminations, truncations, infos

    def step_array(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``step`` without the per-agent dicts, for batched training adapters.

        ``actions`` is an (N, action size) array, row k for ``bar_k``. Returns
        ``(observations (N, obs size) float32, rewards (N,) float64, new_contacts (N,) int64,
        truncated)``: the values ``step`` puts in its dicts. With failed bars (``failure_step``,
        ``failure_rate``) the arrays keep one row per bar: a failed bar's action row is ignored,
        its reward is 0 after the step it failed in, and ``failed`` (N,) says which bars failed.
        Same validation, dynamics and episode record (pickle replays it), so the two forms
        can be mixed within an episode. The observation array is the env's own: copy it
        to keep it past the next step. The step's new contacts with static bodies are in
        ``new_static_contacts`` (N,) int64.
        """
        if self._episode is None:  # (the test inline: a call fewer per step)
            self._require_reset("step_array()")
        act = action_array(actions, self.possible_agents if self.agents else [], self._action_size)
        if self._failures is not None and self._swarm.failed.any():  # a failed bar's row is ignored
            act[self._swarm.failed] = 0.0
        if not self._clip_warned and self._backend.clipped(act, ACTION_LOW, ACTION_HIGH):
            self._clip_warned = warn_out_of_bounds(act, self.possible_agents)
        obs, reward, new_contacts, truncated = self._advance(act)
        if new_contacts is self._no_contacts:  # the kept zeros (no new contact): the caller's own array instead
            new_contacts = np.zeros(self._n_bars, dtype=np.int64)
        return obs, reward, new_contacts, truncated

    def _require_reset(self, what: str) -> None:
        if self._episode is None:
            raise ResetNeeded(f"{what} needs an episode: call reset() first")

    def _advance(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """One control step from validated (N, action size) actions; what ``step_array`` returns, except that the
        new contacts are the env's kept zeros (``_no_contacts``, never to be handed out or written) on a step
        without new contacts: ``step_array`` returns new zeros then, ``step`` reads them into its infos.

        Commands -> physics -> derived quantities -> scenario (reward), then the reward mode
        and the failed bars' zeros, the episode's end.
        """
        cfg, record = self.config, self._swarm
        # ---- commands
        failing = self._failures is not None
        if failing or self._actuation is not None:  # failures, delay and noise draw only for finite actions
            if not np.isfinite(act).all():
                raise_not_finite(act, self.possible_agents)
        if failing:  # who fails at the start of this step: from now on held still
            self._newly_failed = self._failures.draw(record.cycle, record.failed, self.np_random)
            record.failed = record.failed | self._newly_failed
        applied = act
        if self._actuation is not None:
            applied = self._actuation.apply(act, self.np_random)
        if failing and record.failed.any():
            applied = np.where(record.failed[:, None], 0.0, applied)
        world = record.world
        if not self._embodiment.commands(applied, record.state, world, self._backend):
            raise_not_finite(act, self.possible_agents)
        self._episode["actions"].append(act)  # only actions that were applied: pickle replays them
        # ---- physics
        world.advance()
        # ---- derived quantities: contacts, then the new state's graph, distances, shares, observations
        record.count_contacts(world, self._no_contacts)
        record.previous = record.snap
        record.cycle += 1
        self._refresh()
        # ---- scenario: the task's reward
        reward = self._scenario.reward(self._view)
        if cfg.reward == "global":
            reward = np.full(cfg.n_bars, reward.mean())
        if failing and record.failed.any():  # bars failed in an earlier step earn nothing
            reward = np.where(record.failed & ~self._newly_failed, 0.0, reward)
        truncated = record.cycle >= cfg.max_cycles
        if truncated:
            self.agents = []
        elif failing and self._newly_failed.any():  # terminated: they leave the agent list
            self.agents = [a for a, dead in zip(self.possible_agents, record.failed.tolist()) if not dead]
        if self.render_mode == "human":
            self.render()
        return record.snap.obs, reward, record.new_contacts, truncated

    def _refresh(self, begin: bool = False) -> None:
        """Read the world, derive graph, distances, J shares and observations, then the scenario's (at reset: begin)."""
        record, cfg = self._swarm, self.config
        record.state = record.world.state()
        snap = record.snap = self._backend.snapshot(record.state, self._static_edges)
        if self._embodiment_observes:
            record.body_state = self._embodiment.observe(record.world, record.state, snap.obs, self.obs_layout, cfg)
        self._record_spread()
        scenario = self._scenario
        if self._scenario_updates:
            scenario.update(self._view)
        if self._scenario_block:  # the scenario's block after the embodiment's layout, into the columns left for it
            self._write_block(snap.obs, scenario.observation_block(self._view))
        if self._sensing is not None:  # what the bars' sensors make of it (barswarm_env/sensing.py)
            sense = self._sensing.begin if begin else self._sensing.observe
            snap.obs = sense(snap.obs, self.np_random)

    def _write_block(self, obs: np.ndarray, block) -> None:
        """Write the scenario's block into ``obs``' last columns (cast to float32 as ``astype`` does); a block
        of another shape raises ``ValueError`` (it would broadcast silently), as does None for declared fields."""
        out = obs[:, self.obs_layout.size :]
        if block is None and not out.shape[1]:  # no fields, no block
            return
        block = np.asarray(block)
        if block.shape != out.shape:
            raise ValueError(
                f"{type(self._scenario).__name__}.observation_block returned shape {block.shape}: must be "
                f"{out.shape} = (n_bars, observation_size of its observation_fields)"
            )
        out[...] = block

    def _record_spread(self) -> None:
        """Note the cycle if the swarm's diameter now exceeds ``aggregation_diameter`` (for time_to_aggregate)."""
        cfg, record = self.config, self._swarm
        snap = record.snap
        if self._complete:  # every pair is an edge: the widest edge is the diameter
            widest = snap.widest_edge
            if widest is None:
                widest = snap.edge_d.max() if len(snap.edge_d) else -np.inf
            if widest > cfg.aggregation_diameter:
                record.last_spread_cycle = record.cycle
            return
        if snap.spread_bound is not None and snap.spread_bound >= 0:  # the backend's bound test decided it
            if snap.spread_bound:
                record.last_spread_cycle = record.cycle
            return
        widest = lambda: self._view.pair_extremes()[1]  # noqa: E731  (only called when the bounds cannot decide)
        if self._backend.diameter_exceeds(
            record.state[:, :2], snap.theta, self._h, cfg.aggregation_diameter, None, widest
        ):
            record.last_spread_cycle = record.cycle

    def _observations(self) -> dict[str, np.ndarray]:
        return dict(zip(self.possible_agents, self._swarm.snap.obs))

    # ---------------------------------------------------------------- views
    @property
    def _world(self):
        """The episode's physics world, built by every reset so that no pymunk state outlives its episode."""
        return self._swarm.world

    def state(self) -> np.ndarray:
        self._require_reset("state()")
        record = self._swarm
        return build_state(record.state[:, :2], record.snap.theta, record.state[:, VX : OMEGA + 1], self._h)

    poses = _viewed("poses")
    body_angles = _viewed("body_angles", "body_angle", copy=True)
    velocities = _viewed("velocities", "velocity", copy=True)
    distance_matrix = _viewed("distance_matrix")
    edges = _viewed("edges", copy=True)
    adjacency = _viewed("adjacency")
    touching = _viewed("touching")
    touching_static = _viewed("touching_static")
    new_static_contacts = _viewed("new_static_contacts", copy=True)
    failed = _viewed("failed", copy=True)
    body_state = _viewed("body_state")

    @property
    def failed_bars_possible(self) -> bool:
        """True if bars can fail in this env's episodes (``failure_step`` or ``failure_rate`` set)."""
        return self._failures is not None

    @property
    def swarm(self) -> SwarmView:
        """The read-only ``SwarmView`` of the current step, the one scenarios are handed (kept across resets)."""
        self._require_reset("swarm")
        return self._view

    @property
    def embodiment(self):
        """The ``barswarm_env.embodiments`` plug-in of this env's body (``config.embodiment``)."""
        return self._embodiment

    @property
    def scenario(self):
        """The scenario object (``barswarm_env.scenarios.Scenario``): its static bodies are ``scenario.statics``."""
        return self._scenario

    def swarm_metrics(self) -> dict[str, float]:
        """Metrics of the current state: the scenario's ``metrics``, the embodiment's, the failed bars'; a pure read.

        ``time_to_aggregate`` is the first time from which the diameter has stayed at
        or below ``aggregation_diameter`` (inf while it is above): every step records
        whether the swarm was spread wider, so the value does not depend on how often
        this method is called.
        """
        self._require_reset("swarm_metrics()")
        record, cfg = self._swarm, self.config
        metrics = self._scenario.metrics(self._view)
        metrics.update(self._embodiment.metrics(record.body_state, cfg))
        if self._failures is not None:  # failed bars: how many, and whether the live ones aggregate
            metrics.update(failure_metrics(record.failed, record.state, record.snap.theta, cfg))
        return metrics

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
        return extra(self._swarm.body_state, self.config)

    # --------------------------------------------------------------- render
    def render(self):
        self._require_reset("render()")
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from .render import SwarmRenderer

            self._renderer = SwarmRenderer(
                self.render_mode, self.config.render_size, self._scenario.view()[1], self.metadata["render_fps"]
            )
        swarm = self._view
        extras = self._embodiment.render_extras(swarm.body_state, self.config)
        if self._scenario.has_render_extras:
            extras["extras"] = self._scenario.render_extras
        centre = self._scenario.view()[0]  # None follows the swarm
        return self._renderer.render(
            swarm.poses, self._h, self.config.bar_radius, swarm.edges, swarm.touching, centre=centre, **extras
        )

    # --------------------------------------------------------------- pickle
    def __getstate__(self) -> dict:
        """Constructor arguments (EzPickle) plus the current episode as seed, options and actions.

        pymunk's own copy loses its solver's warm-start state, so a copied space does
        not continue bit for bit; replaying the episode from its reset does, because
        the env is deterministic. Unpickling costs one replay of the episode's steps.
        """
        state = EzPickle.__getstate__(self)
        if self._episode is not None:
            state["_episode"] = copy.deepcopy(self._episode)
        return state

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        episode = state.pop("_episode", None)
        EzPickle.__setstate__(self, state)
        if episode is None:
            return
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self.np_random.bit_generator.state = episode["rng"]
        render_mode, self.render_mode = self.render_mode, None  # no drawing while replaying
        self.reset(options=episode["options"])
        self.np_random_seed = episode["seed"]
        self._episode["seed"] = episode["seed"]
        for act in episode["actions"]:
            self._advance(act)
        self._clip_warned = any(np.any(np.abs(act) > 1.0) for act in episode["actions"])
        self.render_mode = render_mode

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _checked_seed(seed) -> int:
    """``reset``'s seed as gymnasium takes it, with barswarm's error style."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed={seed!r} is invalid: must be None or an int >= 0")
    if seed < 0:
        raise ValueError(f"seed={seed!r} is invalid: must be None or an int >= 0")
    return int(seed)
