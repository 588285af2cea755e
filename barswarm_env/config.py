"""BarSwarmConfig: every tunable number of the environment, with its default, once.

The dataclass is frozen and validated at construction: a bad value raises
``ValueError`` (or ``TypeError`` for a wrong type) naming the field, the value
and what is allowed. ``make_config(**kwargs)`` is the keyword front door used by
``barswarm_v0.parallel_env``: it applies a scenario preset, then the caller's
keywords, and rejects unknown keywords with the closest field name.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

CONSENSUS_MODES = ("paper", "nematic", "none")
TOPOLOGIES = ("complete", "ring", "random", "proximity")
EMBODIMENTS = ("bar", "unicycle")
REWARD_MODES = ("potential", "global")
#: What the potential's barrier b / (.) acts on: the centreline segment distance d
#: (the paper's printed J, for infinitely thin bars) or the clearance d - 2 contact_radius.
BARRIERS = ("centreline", "clearance")

#: Scenario presets: overrides applied before the caller's keywords. The paper's
#: runs (section V) both use 2h = 0.665 m, which is the default half length.
SCENARIO_PRESETS: dict[str, dict[str, Any]] = {
    "random": {},
    "paper_simulation": {"n_bars": 10, "spawn_size": 6.0},
    "paper_experiment": {"n_bars": 3, "spawn_size": 3.0},
}
#: Further overrides of a preset for one embodiment. Ten aggregated bars rest 0.07-0.08 m
#: apart at b = 0.02, closer than the robots under their ends can pass (hundreds of
#: robot-robot contacts per episode, measured); b = 0.1 keeps them clear.
EMBODIMENT_PRESETS: dict[tuple[str, str], dict[str, Any]] = {
    ("paper_simulation", "unicycle"): {"repulsion": 0.1},
}


def _positive(low_open: float = 0.0):
    return {"low": low_open, "low_open": True}


@dataclass(frozen=True)
class BarSwarmConfig:
    """Resolved configuration of one barswarm environment (units: m, s, rad, kg, N)."""

    scenario: str = field(default="random", metadata={"choices": tuple(SCENARIO_PRESETS)})
    n_bars: int = field(default=10, metadata={"int": True, "low": 2})
    half_length: float | tuple[float, ...] = field(default=0.3325, metadata={"per_bar": True})
    bar_radius: float = field(default=0.02, metadata=_positive())
    bar_mass: float = field(default=1.0, metadata=_positive())
    attraction: float = field(default=1.0, metadata=_positive())
    repulsion: float = field(default=0.02, metadata={"low": 0.0})
    consensus_gain: float = field(default=1.0, metadata={"low": 0.0})
    consensus: str = field(default="paper", metadata={"choices": CONSENSUS_MODES})
    barrier: str = field(default="centreline", metadata={"choices": BARRIERS})
    #: barrier="clearance": below this clearance (m) the barrier continues along its tangent,
    #: so J and the reward stay finite (and C^1) when bars do touch, e.g. under a random policy.
    clearance_floor: float = field(default=0.001, metadata=_positive())
    topology: str = field(default="complete", metadata={"choices": TOPOLOGIES})
    interaction_radius: float = field(default=1.0, metadata=_positive())
    edge_probability: float = field(default=0.3, metadata={"low": 0.0, "high": 1.0})
    embodiment: str = field(default="bar", metadata={"choices": EMBODIMENTS})
    max_speed: float = field(default=0.5, metadata=_positive())
    max_turn_rate: float = field(default=1.5, metadata=_positive())
    max_force: float = field(default=20.0, metadata=_positive())
    max_torque: float = field(default=5.0, metadata=_positive())
    robot_mass: float = field(default=0.5, metadata=_positive())
    robot_radius: float = field(default=0.02, metadata=_positive())
    control_offset: float = field(default=0.051, metadata=_positive())
    coupling_backlash: float = field(default=0.002, metadata={"low": 0.0})
    robot_max_speed: float = field(default=0.8, metadata=_positive())
    robot_max_turn_rate: float = field(default=10.0, metadata=_positive())
    robot_max_force: float = field(default=20.0, metadata=_positive())
    robot_max_torque: float = field(default=2.0, metadata=_positive())
    dt: float = field(default=0.05, metadata=_positive())
    substeps: int = field(default=5, metadata={"int": True, "low": 1})
    max_cycles: int = field(default=500, metadata={"int": True, "low": 1})
    spawn_size: float = field(default=6.0, metadata=_positive())
    spawn_gap: float = field(default=0.2, metadata=_positive())
    observed_neighbors: int = field(default=9, metadata={"int": True, "low": 1})
    reward: str = field(default="potential", metadata={"choices": REWARD_MODES})
    collision_penalty: float = field(default=1.0, metadata={"low": 0.0})
    reward_scale: float = field(default=1.0, metadata=_positive())
    aggregation_diameter: float = field(default=1.0, metadata=_positive())
    render_size: int = field(default=600, metadata={"int": True, "low": 64})

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(f, getattr(self, f.name), self))
        self._check_relations()

    # ------------------------------------------------------------------ derived
    @property
    def half_lengths(self) -> np.ndarray:
        """Half length of every bar, shape (n_bars,)."""
        return np.broadcast_to(np.asarray(self.half_length, dtype=float), (self.n_bars,)).copy()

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
        return math.sqrt(2.0) * self.max_speed + self.max_turn_rate * float(np.max(self.half_lengths))

    @property
    def contact_radius(self) -> float:
        """Distance from a bar's centreline within which its body (bar or carrying robots) may reach.

        Bars: ``bar_radius``. Unicycles: a robot disc lies within ``control_offset +
        robot_radius`` of its control point, which stays within ``coupling_backlash`` of its bar end.
        """
        if self.embodiment == "unicycle":
            return max(self.bar_radius, self.control_offset + self.robot_radius + self.coupling_backlash)
        return self.bar_radius

    @property
    def barrier_offset(self) -> float:
        """What the barrier subtracts from d: 0 (centreline) or 2 * contact_radius (clearance)."""
        return 2.0 * self.contact_radius if self.barrier == "clearance" else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (round-trips through ``make_config(**d)``)."""
        d = dataclasses.asdict(self)
        if isinstance(d["half_length"], tuple):
            d["half_length"] = list(d["half_length"])
        return d

    # --------------------------------------------------------------- relations
    def _check_relations(self) -> None:
        h_min = float(np.min(self.half_lengths))
        if self.bar_radius >= h_min:
            raise ValueError(
                f"bar_radius={self.bar_radius!r} is invalid: must be smaller than the shortest half_length ({h_min!r})"
            )
        # Anti-tunnelling: in one physics step no point of a bar may travel more
        # than its half thickness, so two bars closing head-on at full speed
        # overlap before they can pass through each other.
        travel = self.max_point_speed * self.physics_dt
        if travel > self.bar_radius:
            raise ValueError(
                f"max_speed={self.max_speed!r}, max_turn_rate={self.max_turn_rate!r}, "
                f"dt={self.dt!r}, substeps={self.substeps!r} are invalid together: a bar "
                f"point may travel {travel:.4g} m per physics step, more than "
                f"bar_radius={self.bar_radius!r}; need (sqrt(2) * max_speed + max_turn_rate * "
                "max(half_length)) * dt / substeps <= bar_radius (raise substeps)"
            )
        if self.embodiment == "unicycle":
            robot_travel = (self.robot_max_speed + self.robot_max_turn_rate * self.control_offset) * self.physics_dt
            if robot_travel > self.robot_radius:
                raise ValueError(
                    f"robot_max_speed={self.robot_max_speed!r}, robot_max_turn_rate={self.robot_max_turn_rate!r}, "
                    f"dt={self.dt!r}, substeps={self.substeps!r} are invalid together: a robot may travel "
                    f"{robot_travel:.4g} m per physics step, more than robot_radius={self.robot_radius!r}"
                )
        if self.barrier == "clearance" and self.spawn_gap <= self.barrier_offset + self.clearance_floor:
            raise ValueError(
                f"spawn_gap={self.spawn_gap!r} is invalid with barrier='clearance': must exceed "
                f"2 * contact_radius + clearance_floor = {self.barrier_offset + self.clearance_floor!r}"
            )
        if self.spawn_gap < 2 * self.bar_radius:
            raise ValueError(
                f"spawn_gap={self.spawn_gap!r} is invalid: must be at least 2 * bar_radius "
                f"= {2 * self.bar_radius!r} so that spawned bars do not touch"
            )


def _check_field(f: dataclasses.Field, value: Any, cfg: BarSwarmConfig) -> Any:
    meta = f.metadata
    name = f.name
    if "choices" in meta:
        if not isinstance(value, str):
            raise TypeError(f"{name}={value!r} is invalid: must be a str, one of {meta['choices']}")
        if value not in meta["choices"]:
            raise ValueError(f"{name}={value!r} is invalid: must be one of {meta['choices']}")
        return value
    if meta.get("per_bar"):
        return _check_half_length(value, cfg.n_bars)
    if meta.get("int"):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise TypeError(f"{name}={value!r} is invalid: must be an int")
        value = int(value)
    else:
        value = _as_float(name, value)
    _check_range(name, value, meta)
    return value


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}={value!r} is invalid: must be a real number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r} is invalid: must be finite")
    return value


def _check_range(name: str, value: float, meta: dict) -> None:
    low, high = meta.get("low"), meta.get("high")
    if low is not None and (value < low or (meta.get("low_open") and value == low)):
        bound = f"> {low}" if meta.get("low_open") else f">= {low}"
        raise ValueError(f"{name}={value!r} is invalid: must be {bound}")
    if high is not None and value > high:
        raise ValueError(f"{name}={value!r} is invalid: must be <= {high}")


def _check_half_length(value: Any, n_bars: int) -> float | tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (numbers.Real, list, tuple, np.ndarray)):
        raise TypeError(
            f"half_length={value!r} is invalid: must be a positive number or a sequence "
            f"of n_bars={n_bars} positive numbers"
        )
    if isinstance(value, numbers.Real):
        h = _as_float("half_length", value)
        _check_range("half_length", h, _positive())
        return h
    values = tuple(_as_float("half_length", v) for v in np.asarray(value, dtype=object).ravel())
    if len(values) != n_bars or np.ndim(value) != 1:
        raise ValueError(
            f"half_length={value!r} is invalid: a sequence must have one value per bar "
            f"(n_bars={n_bars}), got shape {np.shape(value)}"
        )
    for v in values:
        _check_range("half_length", v, _positive())
    return values


FIELD_NAMES = tuple(f.name for f in dataclasses.fields(BarSwarmConfig))


def make_config(**kwargs: Any) -> BarSwarmConfig:
    """Build a config from keywords: scenario preset first, then the keywords."""
    unknown = [k for k in kwargs if k not in FIELD_NAMES]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, FIELD_NAMES, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise TypeError(f"unknown config field {key!r}{hint} Known fields: {', '.join(FIELD_NAMES)}")
    scenario = kwargs.get("scenario", BarSwarmConfig.scenario)
    if scenario not in SCENARIO_PRESETS:
        raise ValueError(f"scenario={scenario!r} is invalid: must be one of {tuple(SCENARIO_PRESETS)}")
    embodiment = kwargs.get("embodiment", BarSwarmConfig.embodiment)
    preset = {**SCENARIO_PRESETS[scenario], **EMBODIMENT_PRESETS.get((scenario, embodiment), {})}
    return BarSwarmConfig(**{**preset, **kwargs})
