"""The scenario registry: scenario name -> the module (or class) that implements it.

Light on purpose: it imports nothing of barswarm, so the construction layer lists the names
(the choices of ``BarSwarmConfig.scenario``) without loading any scenario; a
scenario's module is imported the first time its class is asked for.

A built-in scenario is one module defining ``SCENARIO = <its Scenario subclass>``
plus one line in ``BUILTIN``; other code (a test, a user package) calls
``register(name, cls_or_module_path)``. A path ``"module:Class"`` names a class other
than ``SCENARIO`` (one module may hold variants, e.g. two presets of one task).
"""

from __future__ import annotations

import importlib
from typing import Any

#: Built-in scenarios: name -> module defining ``SCENARIO``.
BUILTIN: dict[str, str] = {
    "random": "barswarm_env.scenarios.random",
    "paper_simulation": "barswarm_env.scenarios.paper_simulation",
    "paper_experiment": "barswarm_env.scenarios.paper_experiment",
    "orchard": "barswarm_env.scenarios.orchard.scenario",
    "orchard_aggregate": "barswarm_env.scenarios.orchard.scenario:OrchardAggregate",
    "orchard_transit": "barswarm_env.scenarios.orchard.scenario:OrchardTransit",
}

_REGISTRY: dict[str, Any] = dict(BUILTIN)


def scenario_names() -> tuple[str, ...]:
    """Registered scenario names, built-ins first, then in registration order."""
    return tuple(_REGISTRY)


def register(name: str, target: Any) -> None:
    """Register ``target`` as ``name``: a ``Scenario`` subclass, a module path (its ``SCENARIO``), or "module:Class"."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"scenario name {name!r} is invalid: must be a Python identifier such as 'walled_square'")
    if not isinstance(target, (str, type)):
        raise TypeError(f"scenario {name!r}: target must be a Scenario subclass or a module path, got {target!r}")
    if name in _REGISTRY and _REGISTRY[name] is not target:
        raise ValueError(f"scenario {name!r} is already registered (to {_REGISTRY[name]!r}); unregister it first")
    _REGISTRY[name] = target


def unregister(name: str) -> None:
    """Remove a scenario added with ``register`` (the built-ins stay)."""
    if name in BUILTIN:
        raise ValueError(f"scenario {name!r} is built in and cannot be unregistered")
    if name not in _REGISTRY:
        raise ValueError(f"scenario {name!r} is not registered: registered are {scenario_names()}")
    del _REGISTRY[name]


def make_scenario(config: Any) -> Any:
    """The configured scenario's object: ``scenario_class(config.scenario)(config)``."""
    return scenario_class(config.scenario)(config)


def scenario_class(name: str) -> type:
    """The ``Scenario`` subclass registered as ``name`` (importing its module on first use)."""
    if name not in _REGISTRY:
        raise ValueError(f"scenario={name!r} is invalid: must be one of {scenario_names()}")
    target = _REGISTRY[name]
    if isinstance(target, str):
        module, _, attribute = target.partition(":")
        target = getattr(importlib.import_module(module), attribute or "SCENARIO")
        _REGISTRY[name] = target
    return target
