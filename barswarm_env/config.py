"""BarSwarmConfig: every tunable number of the environment, with its default, once.

A leaf of data and field checks: this module imports nothing of the package but
``field_checks`` and ``consensus``'s table of mode names, so any module may import it.

The dataclass is frozen. ``BarSwarmConfig(...)`` itself checks every field (``field_checks``)
and the relations between fields that need nothing but the config: a bad value raises
``ValueError`` (or ``TypeError`` for a wrong type) naming the field, the value and what is
allowed. The scenario presets, the scenario's own parameters (``scenario_params``) and the
checks that need the scenario and embodiment plug-ins are the construction layer's
(``barswarm_env.construction``): every public path builds through it (``make_config(...)``,
``parallel_env(**kwargs)``, ``parallel_env(config=cfg, **kwargs)``, ``cfg.replace(...)``,
``make_config(**saved_config_json)``), and only a config built there knows its embodiment
(``embodiment_model`` and what derives from it). See ``BarSwarmConfig``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .consensus import NAMES as CONSENSUS_MODES
from .field_checks import check_field as _check_field
from .field_checks import positive as _positive

TOPOLOGIES = ("complete", "ring", "random", "proximity")
REWARD_MODES = ("potential", "global")
#: What the potential's barrier b / (.) acts on: the centreline segment distance d
#: (the paper's printed J, for infinitely thin bars) or the clearance d - 2 contact_radius.
BARRIERS = ("centreline", "clearance")
#: Metadata of the two fields that name a plug-in: a registered name (a str here; the
#: construction layer checks it against its registry).
PLUGIN_NAME = {"name": True}


#: Upper bound of the potential's gains (and of the reward's scale and penalty): far above any
#: useful value, low enough that J, its gradient and the rewards stay finite.
MAX_GAIN = 1e6
#: Physics steps per control step at most (a loop of more would never end in practice).
MAX_SUBSTEPS = 1000
#: Longest observation_delay and command_delay (steps): the delay lines hold that many
#: observations or actions per bar.
MAX_DELAY = 1000
#: Upper bound of the noise fields' standard deviations: far beyond any useful value, low enough
#: that noisy observations (float32) and the distances computed from them stay finite.
MAX_NOISE = 1e6
NOISE_RANGE = {"low": 0.0, "high": MAX_NOISE}
#: Contact solver iterations per physics step at most (each iteration visits every contact).
MAX_SOLVER_ITERATIONS = 100_000


#: Accepted masses (kg) of bars and robots: outside, pymunk's moments and impulses overflow or
#: underflow into a NaN state.
MASS_RANGE = {"low": 1e-6, "high": 1e6, "why": " (outside, pymunk's moments and impulses overflow)"}
#: Start coordinates are bounded where float64 spacing is 1/ROUNDING_ULPS of the finer of
#: start_margin and one physics step's travel: rounding in the contact test and in a step
#: (a few spacings) stays far below both.
ROUNDING_ULPS = 64
#: Thickness (m) of the box at the core of each bar's rounded collision shape; the shape's
#: rounding radius is bar_radius - CORE_THICKNESS / 2, so its flat sides lie at bar_radius.
#: A constant of the shape's construction, not a setting: the capsule's size does not depend
#: on it (only on bar_radius); it only has to be far thinner than any bar_radius.
CORE_THICKNESS = 1e-6


@dataclass(frozen=True, init=False)
class BarSwarmConfig:
    """Configuration of one barswarm environment (units: m, s, rad, kg, N).

    Build one with ``make_config(**fields)`` (or let ``parallel_env(**fields)`` do it): the
    fields the caller gives win, the others come from the scenario's preset (its ``preset`` and
    ``embodiment_presets``, ``barswarm_env.scenarios``), then from the field defaults; the
    scenario's own parameters (the orchard's rows and trunks, ``scenario_params``) are given as
    keywords like the fields; unknown names are refused with the closest name; the plug-ins'
    checks run (``barswarm_env.construction``). Such a config remembers which fields were
    given, so ``cfg.replace(scenario=...)`` re-applies the new preset to every field the caller
    never set. ``dataclasses.replace`` copies every value verbatim, as it does for any dataclass.

    ``BarSwarmConfig(**fields)`` called directly is the bare dataclass: the given fields, the
    defaults for the others, every field checked and the relations that need nothing but these
    fields (thickness against length, travel per physics step, spawn gap, failures, delays); no
    preset is applied, no scenario parameter accepted and no plug-in consulted, and its
    ``embodiment_model`` (with what derives from it: ``thinnest_radius``, ``contact_radius``,
    ``actuator_pushes``, ``collision_slop``, ``barrier_offset``) raises ``TypeError``. It
    remembers its given fields too: ``parallel_env(config=bare, **kwargs)`` builds the full
    config from them (presets filling the rest), and ``bare.replace(...)`` is bare again.
    """

    scenario: str = field(default="random", metadata=PLUGIN_NAME)
    n_bars: int = field(default=10, metadata={"int": True, "low": 2})
    half_length: float | tuple[float, ...] = field(default=0.3325, metadata={"per_bar": True})
    bar_radius: float = field(default=0.02, metadata=_positive())
    bar_mass: float = field(default=1.0, metadata=MASS_RANGE)
    attraction: float = field(default=1.0, metadata=_positive(high=MAX_GAIN))
    repulsion: float = field(default=0.02, metadata={"low": 0.0, "high": MAX_GAIN})
    consensus_gain: float = field(default=1.0, metadata={"low": 0.0, "high": MAX_GAIN})
    consensus: str = field(default="paper", metadata={"choices": CONSENSUS_MODES})
    barrier: str = field(default="centreline", metadata={"choices": BARRIERS})
    #: barrier="clearance": below this clearance (m) the barrier continues along its tangent,
    #: so J and the reward stay finite (and C^1) when bars do touch, e.g. under a random policy.
    clearance_floor: float = field(default=0.001, metadata=_positive())
    topology: str = field(default="complete", metadata={"choices": TOPOLOGIES})
    interaction_radius: float = field(default=1.0, metadata=_positive())
    edge_probability: float = field(default=0.3, metadata={"low": 0.0, "high": 1.0})
    embodiment: str = field(default="bar", metadata=PLUGIN_NAME)
    max_speed: float = field(default=0.5, metadata=_positive())
    max_turn_rate: float = field(default=1.5, metadata=_positive())
    max_force: float = field(default=20.0, metadata=_positive())
    max_torque: float = field(default=5.0, metadata=_positive())
    robot_mass: float = field(default=0.5, metadata=MASS_RANGE)
    robot_radius: float = field(default=0.02, metadata=_positive())
    control_offset: float = field(default=0.051, metadata=_positive())
    coupling_backlash: float = field(default=0.002, metadata={"low": 0.0})
    robot_max_speed: float = field(default=0.8, metadata=_positive())
    robot_max_turn_rate: float = field(default=10.0, metadata=_positive())
    robot_max_force: float = field(default=20.0, metadata=_positive())
    robot_max_torque: float = field(default=2.0, metadata=_positive())
    dt: float = field(default=0.05, metadata=_positive())
    substeps: int = field(default=5, metadata={"int": True, "low": 1, "high": MAX_SUBSTEPS})
    max_cycles: int = field(default=500, metadata={"int": True, "low": 1})
    spawn_size: float = field(default=6.0, metadata=_positive())
    spawn_gap: float = field(default=0.2, metadata=_positive())
    # topology="proximity" only: grow the spawn so that the interaction graph at reset is connected
    spawn_connected: bool = field(default=False, metadata={"bool": True})
    observed_neighbors: int = field(default=9, metadata={"int": True, "low": 1})
    reward: str = field(default="potential", metadata={"choices": REWARD_MODES})
    collision_penalty: float = field(default=1.0, metadata={"low": 0.0, "high": MAX_GAIN})
    reward_scale: float = field(default=1.0, metadata=_positive(high=MAX_GAIN))
    aggregation_diameter: float = field(default=1.0, metadata=_positive())
    #: Side (px) of a rendered frame. The upper bound is a poster-sized frame, far inside what pygame
    #: handles (docs/env-inputs.md says why).
    render_size: int = field(default=600, metadata={"int": True, "low": 64, "high": 8192})
    #: Overlap the contact solver leaves uncorrected, as a fraction of the thinnest body's
    #: radius (bar_radius, and robot_radius with embodiment="unicycle"): pymunk's collision_slop.
    contact_slop: float = field(default=0.1, metadata={"low": 0.0, "high": 1.0})
    #: Fraction of the overlap beyond the slop that the contact solver removes in each physics
    #: step (sets pymunk's collision_bias = (1 - contact_correction) ** (1 / physics_dt)).
    contact_correction: float = field(default=0.8, metadata={"low": 0.0, "low_open": True, "high": 1.0})
    #: Contact solver iterations per physics step (pymunk's Space.iterations; 10 is pymunk's default)
    #: of a swarm up to solver_layers deep (``crowd_layers``); deeper crowds get more (``contact_iterations``).
    solver_iterations: int = field(default=10, metadata={"int": True, "low": 1, "high": MAX_SOLVER_ITERATIONS})
    #: Crowd depth (``crowd_layers``) that solver_iterations hold: 10 default bars pressed together
    #: stay below half the thickness with 10 iterations (docs/physics-guarantees.md).
    solver_layers: float = field(default=7.5, metadata={"low": 0.0})
    #: Further solver iterations per crowd layer beyond solver_layers: a push travels about one layer
    #: of bars per iteration, so a crowd pressed together needs iterations that grow with its depth
    #: (docs/physics-guarantees.md).
    iterations_per_layer: float = field(default=2.0, metadata={"low": 0.0, "high": MAX_SOLVER_ITERATIONS})
    #: Largest depth (as a fraction of the thinnest body's radius, as for contact_slop) by which
    #: an actuator's saturated force could push its body in one physics step:
    #: max_force * physics_dt**2 / (bar_mass * bar_radius), and likewise for the torque and the
    #: robots' actuators (see ``actuator_pushes``). Stronger actuators overpower the contact solver (its
    #: iterations leak a part of that push into the contact every step) and bars pass through.
    actuator_push: float = field(default=0.2, metadata=_positive())
    #: Anti-tunnelling: largest distance any point of a bar (or robot) may travel in one physics
    #: step, as a fraction of bar_radius (robot_radius). Two bars closing head-on overlap by at
    #: most twice that before the contact acts, so they stay well short of crossing.
    max_step_travel: float = field(default=0.75, metadata={"low": 0.0, "low_open": True, "high": 1.0})
    #: bar embodiment: largest distance a bar's midpoint may travel in one physics step under a
    #: saturated diagonal command, sqrt(2) * max_speed * dt / substeps, as a fraction of bar_radius.
    #: Bars driven straight into a pile overlap by up to twice that before their contact acts
    #: (docs/physics-guarantees.md).
    max_step_translation: float = field(default=0.36, metadata={"low": 0.0, "low_open": True, "high": 1.0})
    #: bar embodiment: smallest max_torque, as a fraction of max_force * max(half_length) (the torque
    #: of the saturated pivot force at the longest bar's tip). A weaker gear lets contacts spin bars
    #: into each other (docs/physics-guarantees.md).
    torque_hold: float = field(default=0.5, metadata={"low": 0.0})
    #: Segment distance beyond 2 * bar_radius that start poses must keep (m): the physics counts a
    #: contact when two bars' capsules touch (distance <= 2 * bar_radius), and the margin covers the
    #: float rounding of that test. It also bounds start coordinates (see ``max_position``).
    start_margin: float = field(default=1e-9, metadata=_positive())
    #: Friction coefficient of the bars' collision shapes (pymunk's Shape.friction, bar-bar contacts).
    bar_friction: float = field(default=0.5, metadata={"low": 0.0, "high": MAX_GAIN})
    #: unicycle: friction coefficient of the robots' discs (robot-robot contacts).
    robot_friction: float = field(default=0.7, metadata={"low": 0.0, "high": MAX_GAIN})
    #: unicycle: heading (rad) both robots of a bar start with, relative to the bar (pi/2: across it).
    robot_start_heading: float = field(default=0.5 * math.pi, metadata={"low": -math.pi, "high": math.pi})
    # ---- imperfect sensing and actuation (barswarm_env/sensing.py, actuation.py; docs/imperfections.md) --
    # Every default is "perfect": 0 (or False) turns the model off and draws no random number.
    #: Std (m) of additive Gaussian noise on each observed neighbour's (and trunk's) relative
    #: position, per axis; the slot's distance is recomputed from the noisy pose.
    sensing_position_noise: float = field(default=0.0, metadata=NOISE_RANGE)
    #: Std (rad) of additive Gaussian noise on each observed neighbour's relative orientation.
    sensing_orientation_noise: float = field(default=0.0, metadata=NOISE_RANGE)
    #: Std (m/s) of additive Gaussian noise on the own velocity reading (v_forward and v_side).
    sensing_velocity_noise: float = field(default=0.0, metadata=NOISE_RANGE)
    #: Std (rad/s) of additive Gaussian noise on the own turn rate reading (omega).
    sensing_turn_rate_noise: float = field(default=0.0, metadata=NOISE_RANGE)
    #: Probability that an observed neighbour is missing from a slot (all zeros, present = 0), per step.
    sensing_drop_probability: float = field(default=0.0, metadata={"low": 0.0, "high": 1.0})
    #: Neighbours farther than this (measured) segment distance (m) are not seen; 0: unlimited.
    sensing_range: float = field(default=0.0, metadata={"low": 0.0})
    #: Steps by which every observation lags behind the world (a ring buffer of delay + 1 observations).
    observation_delay: int = field(default=0, metadata={"int": True, "low": 0, "high": MAX_DELAY})
    #: True: each bar's lag is drawn per step, uniform in 0 ... observation_delay.
    observation_delay_random: bool = field(default=False, metadata={"bool": True})
    #: Steps by which every command lags behind the action given (zero actions at first).
    command_delay: int = field(default=0, metadata={"int": True, "low": 0, "high": MAX_DELAY})
    #: Std of multiplicative Gaussian noise on every action component: a * (1 + e).
    actuation_gain_noise: float = field(default=0.0, metadata=NOISE_RANGE)
    #: Std of additive Gaussian noise on every (normalised) action component.
    actuation_noise: float = field(default=0.0, metadata=NOISE_RANGE)
    #: Wheeled carriers (unicycle): each robot delivers 1 - s of its command, s uniform in [0, wheel_slip].
    wheel_slip: float = field(default=0.0, metadata={"low": 0.0, "high": 1.0})
    #: Failed bars (barswarm_env/failures.py): at the start of step failure_step (0: never),
    #: failure_count live bars drawn at random fail; a failed bar is held still and terminated.
    failure_step: int = field(default=0, metadata={"int": True, "low": 0})
    failure_count: int = field(default=1, metadata={"int": True, "low": 1})
    #: Probability that each live bar fails at the start of each step.
    failure_rate: float = field(default=0.0, metadata={"low": 0.0, "high": 1.0})
    # ---- end of imperfect sensing and actuation -------------------------------------------------
    #: The scenario's own parameters (a frozen dataclass declared by the scenario, ``Scenario.params``,
    #: e.g. ``OrchardParams``), or None for a scenario without any. Each of its fields reads as an
    #: attribute of the config (``cfg.trunk_radius``) and is given and saved flat, like a field.
    scenario_params: Any = field(default=None, metadata={"params": True})

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """The bare config: the given fields (positional in field order, or by keyword), the defaults for the rest."""
        fields = dataclasses.fields(self)
        if len(args) > len(fields):
            raise TypeError(f"BarSwarmConfig takes at most {len(fields)} positional fields, got {len(args)}")
        positional = {f.name: value for f, value in zip(fields, args)}
        twice = sorted(set(positional) & set(kwargs))
        if twice:
            raise TypeError(f"config field {twice[0]!r} given twice (positionally and by keyword)")
        given = {**positional, **kwargs}
        check_names(given, tuple(f.name for f in fields))
        for f in fields:
            object.__setattr__(self, f.name, given[f.name] if f.name in given else f.default)
        object.__setattr__(self, "_given", frozenset(given))
        self.__post_init__()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(f, getattr(self, f.name), self))
        self._check_relations()

    def __getattr__(self, name: str) -> Any:
        """The scenario's parameters read as the config's own attributes (only called when no field matches).

        The value is kept in the instance's ``__dict__`` on its first read, so later reads (every step of a
        scenario reading its parameters) are plain attribute reads; both are frozen, so it never goes stale.
        """
        params = self.__dict__.get("scenario_params")
        if not name.startswith("__") and params is not None and name in params.__dataclass_fields__:
            value = getattr(params, name)
            object.__setattr__(self, name, value)
            return value
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    # ------------------------------------------------------------------ derived
    @property
    def half_lengths(self) -> np.ndarray:
        """Half length of every bar, shape (n_bars,)."""
        return np.broadcast_to(np.asarray(self.half_length, dtype=float), (self.n_bars,)).copy()

    @property
    def shortest_half_length(self) -> float:
        """min(half_length) over the bars, without a per-bar copy (a huge n_bars is refused by the memory check)."""
        return float(np.min(np.asarray(self.half_length, dtype=float)))

    @property
    def longest_half_length(self) -> float:
        """max(half_length) over the bars, without a per-bar copy."""
        return float(np.max(np.asarray(self.half_length, dtype=float)))

    @property
    def n_slots(self) -> int:
        """Neighbour slots in each observation: observed_neighbors, at most n_bars - 1."""
        return min(self.observed_neighbors, self.n_bars - 1)

    @property
    def physics_dt(self) -> float:
        """Length of one pymunk step."""
        return self.dt / self.substeps

    @property
    def max_point_speed(self) -> float:
        """Fastest any point of a bar can move under a saturated command.

        Forward and sideways actions are clipped one by one, so a diagonal command
        moves the midpoint at sqrt(2) * max_speed.
        """
        return math.sqrt(2.0) * self.max_speed + self.max_turn_rate * self.longest_half_length

    def replace(self, **changes: Any) -> BarSwarmConfig:
        """A new config with ``changes`` applied to the fields this one was given; presets fill the rest.

        Built the way this one was: through the construction layer (``make_config``), or bare.
        """
        given = {name: getattr(self, name) for name in self.given_fields}
        build = self.__dict__.get("_build", BarSwarmConfig)
        return build(**{**given, **changes})

    @property
    def given_fields(self) -> frozenset[str]:
        """Names of the fields (and scenario parameters) the caller set; the others come from the
        scenario preset or the defaults. A bare config was given all its fields."""
        return self.__dict__.get("_given", frozenset(FIELD_NAMES))

    @property
    def collision_slop(self) -> float:
        """pymunk's collision_slop (m): contact_slop times the thinnest body's radius."""
        return self.contact_slop * self.thinnest_radius

    @property
    def collision_bias(self) -> float:
        """pymunk's collision_bias: overlap beyond the slop left after one second of correction."""
        return (1.0 - self.contact_correction) ** (1.0 / self.physics_dt)

    @property
    def crowd_layers(self) -> float:
        """Layers of bars from the edge to the centre of the swarm packed into a disc.

        N bars of length 2 h and thickness 2 r pressed together cover N * 4 h r, a disc of radius
        sqrt(4 N h r / pi), which is sqrt(N h / (pi r)) thicknesses (h: the longest half length).
        """
        return math.sqrt(self.n_bars * self.longest_half_length / (math.pi * self.bar_radius))

    @property
    def contact_iterations(self) -> int:
        """pymunk's Space.iterations: solver_iterations, plus iterations_per_layer per layer beyond solver_layers."""
        extra = math.ceil(self.iterations_per_layer * max(0.0, self.crowd_layers - self.solver_layers))
        return min(MAX_SOLVER_ITERATIONS, self.solver_iterations + extra)

    @property
    def embodiment_model(self):
        """The registered ``barswarm_env.embodiments`` plug-in named by ``embodiment`` (set by ``make_config``)."""
        found = self.__dict__.get("_embodiment")
        if found is None:
            raise TypeError(
                f"this config of embodiment={self.embodiment!r} was built by BarSwarmConfig(...) directly, which "
                "checks the fields only: build it with make_config(...) (or parallel_env(config=...)) to use its "
                "embodiment"
            )
        return found

    @property
    def thinnest_radius(self) -> float:
        """Radius of the thinnest colliding body: bar_radius, or also robot_radius with robots."""
        return self.embodiment_model.thinnest_radius(self)

    def actuator_pushes(self) -> dict[str, float]:
        """Per actuator bound: how far its saturated force could push its body in one physics step.

        In units of thinnest_radius, keyed by the bounding field: the bars' actuators
        (max_force, max_torque), or with embodiment="unicycle" the robots' that drive the
        bars instead (robot_max_force, robot_max_torque). A force F on mass m pushes F * physics_dt**2 / m. A torque
        pushes through the force it gives at its lever, torque / h at the tip of the shortest
        bar (half length h) and robot_max_torque / control_offset at a robot's control point,
        but no more than the force that holds the lever's pivot (max_force, robot_max_force):
        a stronger torque only turns the body about its contact. A robot's force and torque
        move the robot and half of its bar.
        """
        return self.embodiment_model.actuator_pushes(self)

    @property
    def max_position(self) -> float:
        """Largest |x| and |y| (m) of a start pose, and largest |theta| * max(half_length).

        There the float64 spacing is 1/ROUNDING_ULPS of the finer of start_margin and one
        physics step's travel at max_speed, so a pose that passes validation does not touch,
        and a bar commanded at top speed still moves by many spacings per physics step.
        """
        finest = min(self.start_margin, self.max_speed * self.physics_dt)
        return finest / (ROUNDING_ULPS * np.finfo(float).eps)

    @property
    def contact_radius(self) -> float:
        """Distance from a bar's centreline within which its body (bar or carrying robots) may reach.

        Bars: ``bar_radius``. Unicycles: a robot disc lies within ``control_offset +
        robot_radius`` of its control point, which stays within ``coupling_backlash`` of its bar end.
        """
        return self.embodiment_model.contact_radius(self)

    @property
    def barrier_offset(self) -> float:
        """What the barrier subtracts from d: 0 (centreline) or 2 * contact_radius (clearance)."""
        return 2.0 * self.contact_radius if self.barrier == "clearance" else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (round-trips through ``make_config(**d)``): every field, and the scenario's
        parameters flat beside them (a saved run's ``config.json``). Runs saved before the orchard
        owned its parameters hold every orchard parameter flat whatever the scenario; they load too."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "scenario_params"}
        if self.scenario_params is not None:
            d.update(dataclasses.asdict(self.scenario_params))
        if isinstance(d["half_length"], tuple):
            d["half_length"] = list(d["half_length"])
        return d

    # --------------------------------------------------------------- relations
    def _check_relations(self) -> None:
        """The relations between fields that need nothing but the fields (``construction`` checks the rest)."""
        h_min = self.shortest_half_length
        if self.bar_radius >= h_min:
            raise ValueError(
                f"bar_radius={self.bar_radius!r} is invalid: must be smaller than the shortest half_length ({h_min!r})"
            )
        # Anti-tunnelling: in one physics step no point of a bar may travel more than
        # max_step_travel of its half thickness, so two bars closing head-on at full speed
        # overlap by less than their thickness before the contact pushes them apart.
        travel = self.max_point_speed * self.physics_dt
        if travel > self.max_step_travel * self.bar_radius:
            raise ValueError(
                f"max_speed={self.max_speed!r}, max_turn_rate={self.max_turn_rate!r}, "
                f"dt={self.dt!r}, substeps={self.substeps!r} are invalid together: a bar "
                f"point may travel {travel:.4g} m per physics step, more than max_step_travel * "
                f"bar_radius = {self.max_step_travel!r} * {self.bar_radius!r}; need (sqrt(2) * max_speed + "
                "max_turn_rate * max(half_length)) * dt / substeps <= max_step_travel * bar_radius (raise substeps)"
            )
        if self.robot_radius >= h_min:
            raise ValueError(
                f"robot_radius={self.robot_radius!r} is invalid: must be smaller than the shortest "
                f"half_length ({h_min!r}): the two robots of a bar hold its ends"
            )
        if self.failure_step > self.max_cycles:
            raise ValueError(
                f"failure_step={self.failure_step!r} is invalid with max_cycles={self.max_cycles!r}: the episode "
                "ends first; must be 0 (no failure) or at most max_cycles"
            )
        if self.failure_count != 1 and self.failure_step == 0:
            raise ValueError(
                f"failure_count={self.failure_count!r} is invalid with failure_step=0: no bar fails at a given "
                "step; set failure_step (or leave failure_count at 1)"
            )
        if self.observation_delay_random and self.observation_delay == 0:
            raise ValueError(
                "observation_delay_random=True is invalid with observation_delay=0: it draws each lag from "
                "0 ... observation_delay; set observation_delay > 0"
            )
        if self.failure_count > self.n_bars:
            raise ValueError(
                f"failure_count={self.failure_count!r} is invalid with n_bars={self.n_bars!r}: must be at most n_bars"
            )
        if self.bar_radius <= CORE_THICKNESS:
            raise ValueError(
                f"bar_radius={self.bar_radius!r} is invalid: must be larger than the collision core's "
                f"thickness {CORE_THICKNESS!r} m"
            )
        if self.spawn_gap < 2 * self.bar_radius + self.start_margin:
            raise ValueError(
                f"spawn_gap={self.spawn_gap!r} is invalid: must be at least 2 * bar_radius + start_margin "
                f"= {2 * self.bar_radius + self.start_margin!r} so that spawned bars do not touch"
            )
        if 0.5 * self.spawn_size > self.max_position:
            raise ValueError(
                f"spawn_size={self.spawn_size!r} is invalid: spawned coordinates must stay within "
                f"max_position = {self.max_position:.6g} m (where float64 still resolves start_margin and "
                "one physics step), so spawn_size must be <= 2 * max_position"
            )
        if self.spawn_connected and self.topology == "proximity" and self.spawn_gap >= self.interaction_radius:
            raise ValueError(
                f"spawn_connected=True needs spawn_gap={self.spawn_gap!r} < interaction_radius="
                f"{self.interaction_radius!r}: a linked bar must be at least spawn_gap and at most "
                "interaction_radius away"
            )


FIELD_NAMES = tuple(f.name for f in dataclasses.fields(BarSwarmConfig))


def check_names(given: dict[str, Any], known: tuple[str, ...]) -> None:
    """``TypeError`` for the first name of ``given`` not in ``known``, with the closest known name."""
    unknown = [k for k in given if k not in known]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(str(key), known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise TypeError(f"unknown config field {key!r}{hint} Known fields: {', '.join(known)}")
