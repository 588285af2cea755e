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

from collections.abc import Callable

from .lazy_registry import LazyRegistry
from .swarm_law import SwarmLawPolicy

_ORCHARD_EXPERT = "baselines.orchard_expert:OrchardExpertPolicy"
#: Built-in scenario experts: scenario name -> ``"module:Class"``.
BUILTIN: dict[str, str] = {
    "orchard": _ORCHARD_EXPERT,
    "orchard_aggregate": _ORCHARD_EXPERT,
    "orchard_transit": _ORCHARD_EXPERT,
}
_REGISTRY = LazyRegistry("scenario", "expert", "walled_square", BUILTIN, callable, "a callable")


def register_expert(scenario: str, expert: str | Callable) -> None:
    """Register the expert policy of ``scenario``: a ``"module:Class"`` path or a callable ``(env) -> policy``."""
    _REGISTRY.register(scenario, expert)


def unregister_expert(scenario: str) -> None:
    """Remove an expert added with ``register_expert`` (the built-ins stay)."""
    _REGISTRY.unregister(scenario)


def expert_for(scenario: str) -> Callable:
    """The factory ``(env) -> policy`` of ``scenario``'s expert: the registered one, else ``SwarmLawPolicy``."""
    return _REGISTRY.get(scenario) if scenario in _REGISTRY else SwarmLawPolicy


def make_expert(env):
    """The expert of ``env``'s scenario, built for ``env``."""
    return expert_for(env.unwrapped.config.scenario)(env)
