"""The construction layer: a full ``BarSwarmConfig`` from keywords, above the scenario and embodiment registries.

``make_config(**kwargs)`` is every public way to a config (``parallel_env(**kwargs)``,
``parallel_env(config=cfg, **kwargs)`` through ``build_config``, ``cfg.replace(...)``,
``make_config(**saved_config_json)``). In order:

1. ``scenario`` and ``embodiment`` are checked against their registries (``SCENARIOS``, ``EMBODIMENTS``);
2. the scenario's preset fills the fields the caller did not give (``SCENARIO_PRESETS``,
   ``EMBODIMENT_PRESETS``: the scenarios' ``preset`` and ``embodiment_presets``);
3. the keywords are routed: config fields to ``BarSwarmConfig``, the scenario's own parameters
   (``Scenario.params``, e.g. the orchard's ``trunk_radius``) to its parameter dataclass, held
   as ``scenario_params``. A parameter of another scenario is accepted only at its default (what
   every run saved before the scenarios owned their parameters holds); any other name is
   refused with the closest known name;
4. ``BarSwarmConfig`` checks the fields and their self-contained relations; then
   ``check_plugins`` runs the checks that need the plug-ins (wheels, actuator pushes, the
   embodiment's and the scenario's own rules).

The memory estimate (``capacity.check_fits``) is not a property of a config but of the
machine an env is built on: the env's constructor calls it, before it allocates anything.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from . import embodiments
from .config import FIELD_NAMES, BarSwarmConfig, check_names
from .field_checks import check_choice
from .scenarios.registry import scenario_class, scenario_names

#: The registered embodiments (``barswarm_env.embodiments``), a live view: one registered later is a choice too.
EMBODIMENTS = embodiments.NAMES
_FIELDS = {f.name: f for f in dataclasses.fields(BarSwarmConfig)}


class _ScenarioChoices:
    """The registered scenario names, read at every check (a scenario registered later is accepted)."""

    def __iter__(self):
        return iter(scenario_names())

    def __contains__(self, name) -> bool:
        return name in scenario_names()

    def __len__(self) -> int:
        return len(scenario_names())

    def __repr__(self) -> str:
        return repr(scenario_names())


#: The registered scenario names, a live view.
SCENARIOS = _ScenarioChoices()


class _PresetView(Mapping):
    """Read-only view of the scenarios' presets, loaded from the registry on access.

    ``SCENARIO_PRESETS[name]``: the scenario's config overrides; ``EMBODIMENT_PRESETS[(name,
    embodiment)]``: its further overrides for one embodiment. Both live in the scenario's module.
    """

    def __init__(self, per_embodiment: bool):
        self._per_embodiment = per_embodiment

    def _items(self) -> dict:
        if not self._per_embodiment:
            return {name: dict(scenario_class(name).preset) for name in scenario_names()}
        return {
            (name, embodiment): dict(overrides)
            for name in scenario_names()
            for embodiment, overrides in scenario_class(name).embodiment_presets.items()
        }

    def __getitem__(self, key):
        return self._items()[key]

    def __iter__(self):
        return iter(scenario_names()) if not self._per_embodiment else iter(self._items())

    def __len__(self) -> int:
        return len(self._items())


#: Scenario presets: overrides applied before the caller's keywords (defined by each scenario).
SCENARIO_PRESETS: Mapping[str, dict[str, Any]] = _PresetView(per_embodiment=False)
#: Further overrides of a scenario's preset for one embodiment, keyed (scenario, embodiment).
EMBODIMENT_PRESETS: Mapping[tuple[str, str], dict[str, Any]] = _PresetView(per_embodiment=True)


def make_config(**kwargs: Any) -> BarSwarmConfig:
    """A config from keywords: the caller's fields and scenario parameters, then the preset, then the defaults."""
    given = dict(kwargs)
    for name, choices in (("scenario", SCENARIOS), ("embodiment", EMBODIMENTS)):
        if name in given:  # the two fields that select presets and parameters are checked first
            check_choice(name, given[name], choices)
    scenario = given.get("scenario", _FIELDS["scenario"].default)
    embodiment = given.get("embodiment", _FIELDS["embodiment"].default)
    cls = scenario_class(scenario)
    _check_names(given, cls.params)
    fields, params = _route({**cls.presets_for(embodiment), **given}, scenario, cls.params)
    cfg = BarSwarmConfig(**fields, scenario_params=params)
    # what the config holds of the caller's names (another scenario's parameters, at their defaults, are dropped)
    own = () if cls.params is None else cls.params.__dataclass_fields__
    object.__setattr__(cfg, "_given", frozenset(k for k in given if k in _FIELDS or k in own))
    object.__setattr__(cfg, "_embodiment", embodiments.get(embodiment))
    object.__setattr__(cfg, "_build", make_config)
    check_plugins(cfg)
    return cfg


def build_config(config: BarSwarmConfig | None = None, **kwargs: Any) -> BarSwarmConfig:
    """The env constructor's config: the fields ``config`` was given (every field of a bare one), then ``kwargs``."""
    if config is None:
        return make_config(**kwargs)
    if not isinstance(config, BarSwarmConfig):
        raise TypeError(f"config must be a BarSwarmConfig, got {type(config).__name__}")
    return make_config(**{**{name: getattr(config, name) for name in config.given_fields}, **kwargs})


def parameter_names(scenario: str) -> tuple[str, ...]:
    """Names of the parameters scenario ``scenario`` declares (``Scenario.params``; () if none)."""
    params = scenario_class(scenario).params
    return () if params is None else tuple(f.name for f in dataclasses.fields(params))


def keyword_names() -> tuple[str, ...]:
    """Every name ``make_config`` may take: the config's fields, then each registered scenario's parameters."""
    names = list(FIELD_NAMES)
    for scenario in scenario_names():
        names += [name for name in parameter_names(scenario) if name not in names]
    return tuple(names)


def _check_names(given: dict[str, Any], params: type | None) -> None:
    own = () if params is None else tuple(f.name for f in dataclasses.fields(params))
    check_names({k: v for k, v in given.items() if _owner(k) is None or k in own}, FIELD_NAMES + own)


def _owner(name: str) -> type | None:
    """The parameter dataclass of a registered scenario that declares ``name``, or None."""
    owners = _owners(name)
    return scenario_class(owners[0]).params if owners else None


def _owners(name: str) -> tuple[str, ...]:
    """The registered scenarios whose parameters include ``name``."""
    return tuple(s for s in scenario_names() if name in getattr(scenario_class(s).params, "__dataclass_fields__", {}))


def _route(merged: dict[str, Any], scenario: str, params: type | None) -> tuple[dict[str, Any], Any]:
    """(config fields, scenario parameters) from the merged keywords."""
    base = merged.pop("scenario_params", None)
    if base is not None and (params is None or not isinstance(base, params)):
        allowed = "None" if params is None else f"None or a {params.__name__}"
        raise TypeError(f"scenario_params={base!r} is invalid with scenario={scenario!r}: must be {allowed}")
    fields = {k: v for k, v in merged.items() if k in _FIELDS}
    declared = () if params is None else params.__dataclass_fields__
    own = {k: v for k, v in merged.items() if k not in _FIELDS and k in declared}
    for name in sorted(merged.keys() - fields.keys() - own.keys()):  # another scenario's parameter: at its default
        owner = _owner(name)
        owner(**{name: merged[name]})  # checked as that scenario checks it
        default = owner.__dataclass_fields__[name].default
        if merged[name] != default:
            raise ValueError(
                f"{name}={merged[name]!r} is invalid with scenario={scenario!r}: it is a parameter of the "
                f"scenario(s) {_owners(name)}, which {scenario!r} does not read; leave it at {default!r}"
            )
    if params is None:
        return fields, None
    return fields, dataclasses.replace(base, **own) if base is not None else params(**own)


def check_plugins(cfg: BarSwarmConfig) -> None:
    """The checks of ``cfg`` that need its embodiment and scenario plug-ins; ``ValueError`` naming the fields."""
    if cfg.wheel_slip > 0 and not cfg.embodiment_model.slip_groups:
        raise ValueError(
            f"wheel_slip={cfg.wheel_slip!r} is invalid with embodiment={cfg.embodiment!r}: it has no "
            "wheeled carriers; use embodiment='unicycle' or wheel_slip=0"
        )
    # Contact solver: the solver's iterations leak part of a saturated actuator's push into
    # the contact each physics step; bounded, the leak stays well inside a body's thickness.
    for name, push in cfg.actuator_pushes().items():
        if push > cfg.actuator_push:
            mass = "robot_mass, bar_mass" if name.startswith("robot") else "bar_mass"
            raise ValueError(
                f"{name}={getattr(cfg, name)!r} is invalid with {mass}, dt={cfg.dt!r}, "
                f"substeps={cfg.substeps!r}: saturated, it could push its body {push:.4g} times "
                f"the thinnest radius {cfg.thinnest_radius!r} m per physics step, more than "
                f"actuator_push={cfg.actuator_push!r}, and would push bars through each other; "
                f"need force * (dt / substeps)**2 / moved mass <= actuator_push * thinnest radius "
                "(lower it, or raise substeps or the mass; see BarSwarmConfig.actuator_pushes)"
            )
    cfg.embodiment_model.check_config(cfg)  # the body's own rules (unicycle: the robots' travel)
    if cfg.barrier == "clearance" and cfg.spawn_gap <= cfg.barrier_offset + cfg.clearance_floor:
        raise ValueError(
            f"spawn_gap={cfg.spawn_gap!r} is invalid with barrier='clearance': must exceed "
            f"2 * contact_radius + clearance_floor = {cfg.barrier_offset + cfg.clearance_floor!r}"
        )
    scenario_class(cfg.scenario).check_config(cfg)  # the scenario's own rules (the orchard's layout)
