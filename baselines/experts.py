"""The expert of each scenario: which policy ``make_policy("expert", env)`` builds for the env's scenario.

A scenario whose task changes what the expert must do (the orchards' trunks and goal) registers
its expert policy here by the scenario's name (``BarSwarmConfig.scenario``); every other scenario
gets the paper's law, ``swarm_law.SwarmLawPolicy``. The env layer never names its experts (it sits
below ``baselines``), so a new scenario adds one line beside its ``barswarm_env.scenarios.register``
line: ``register_expert("walled_square", "my_package.walled:WalledExpert")``. A target is a
``"module:Class"`` path (imported on first use) or a callable ``(env) -> policy``. How the
expert's bar velocities become one embodiment's actions is ``adapter_registry``'s.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from .swarm_law import SwarmLawPolicy

_ORCHARD_EXPERT = "baselines.orchard_expert:OrchardExpertPolicy"
#: Built-in scenario experts: scenario name -> ``"module:Class"``.
BUILTIN: dict[str, str] = {
    "orchard": _ORCHARD_EXPERT,
    "orchard_aggregate": _ORCHARD_EXPERT,
    "orchard_transit": _ORCHARD_EXPERT,
}
_REGISTRY: dict[str, str | Callable] = dict(BUILTIN)


def register_expert(scenario: str, expert: str | Callable) -> None:
    """Register the expert policy of ``scenario``: a ``"module:Class"`` path or a callable ``(env) -> policy``."""
    if not isinstance(scenario, str) or not scenario.isidentifier():
        raise ValueError(f"scenario name {scenario!r} is invalid: must be an identifier such as 'walled_square'")
    if isinstance(expert, str):
        if expert.count(":") != 1:
            raise ValueError(f"expert path {expert!r} is invalid: must be 'module:Class'")
    elif not callable(expert):
        raise TypeError(f"expert of {scenario!r} must be a 'module:Class' path or a callable, got {expert!r}")
    _REGISTRY[scenario] = expert


def unregister_expert(scenario: str) -> None:
    """Remove an expert added with ``register_expert`` (the built-ins stay)."""
    if scenario in BUILTIN:
        raise ValueError(f"the expert of scenario {scenario!r} is built in and cannot be unregistered")
    _REGISTRY.pop(scenario, None)


def expert_for(scenario: str) -> Callable:
    """The factory ``(env) -> policy`` of ``scenario``'s expert: the registered one, else ``SwarmLawPolicy``."""
    found = _REGISTRY.get(scenario, SwarmLawPolicy)
    if isinstance(found, str):
        module, _, attribute = found.partition(":")
        found = getattr(importlib.import_module(module), attribute)
        _REGISTRY[scenario] = found
    return found


def make_expert(env):
    """The expert of ``env``'s scenario, built for ``env``."""
    return expert_for(env.unwrapped.config.scenario)(env)
