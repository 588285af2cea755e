"""Expert adapters by embodiment: how the law's body-frame bar velocity becomes one body's action.

The expert (``swarm_law.SwarmLawPolicy``) computes a velocity for each bar; an adapter turns it
into the embodiment's action and says how much the body slows and lags the law. This registry
maps an embodiment's name (``BarSwarmConfig.embodiment``) to its adapter: the env layer never
names its experts (it sits below ``baselines``), so a new embodiment registers its adapter here,
one line beside its ``barswarm_env.embodiments.register`` line:
``register_adapter("towed_bar", "my_package.towed:TowedExpert")`` (a ``"module:Class"`` path,
imported on first use, or an ``ExpertAdapter`` instance).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

import numpy as np

from barswarm_env.actions import body_velocity_to_action

if TYPE_CHECKING:
    from .swarm_law import ExpertSettings


class ExpertAdapter:
    """How the law's body-frame bar velocity becomes one embodiment's action (registered by embodiment name)."""

    def law_gain(self, settings: ExpertSettings) -> float:
        """Factor the bar-level law is slowed by for this body (any positive gain is still descent on J)."""
        return 1.0

    def guard_lag(self, settings: ExpertSettings) -> float:
        """Seconds the body lags behind a command, added to the clearance guard's horizon."""
        return 0.0

    def actions(self, velocity, obs, layout, config, settings: ExpertSettings) -> np.ndarray:
        """Normalised (N, action size) actions executing body-frame velocities (N, 3)."""
        raise NotImplementedError


class BarExpert(ExpertAdapter):
    """Bars: the velocity is the action, normalised by max_speed and max_turn_rate."""

    def actions(self, velocity, obs, layout, config, settings: ExpertSettings) -> np.ndarray:
        return body_velocity_to_action(velocity, config)


#: Built-in adapters: embodiment name -> ``"module:Class"``.
BUILTIN: dict[str, str] = {
    "bar": "baselines.adapters:BarExpert",
    "unicycle": "baselines.unicycle:UnicycleExpert",
}
_REGISTRY: dict[str, str | ExpertAdapter] = dict(BUILTIN)


def register_adapter(embodiment: str, adapter: str | ExpertAdapter) -> None:
    """Register the expert adapter of ``embodiment``: a ``"module:Class"`` path or an ``ExpertAdapter``."""
    if not isinstance(embodiment, str) or not embodiment.isidentifier():
        raise ValueError(f"embodiment name {embodiment!r} is invalid: must be an identifier such as 'towed_bar'")
    if not isinstance(adapter, (str, ExpertAdapter)):
        raise TypeError(f"adapter of {embodiment!r} must be a 'module:Class' path or an ExpertAdapter, got {adapter!r}")
    if isinstance(adapter, str) and adapter.count(":") != 1:
        raise ValueError(f"adapter path {adapter!r} is invalid: must be 'module:Class'")
    _REGISTRY[embodiment] = adapter


def unregister_adapter(embodiment: str) -> None:
    """Remove an adapter added with ``register_adapter`` (the built-ins stay)."""
    if embodiment in BUILTIN:
        raise ValueError(f"the adapter of {embodiment!r} is built in and cannot be unregistered")
    _REGISTRY.pop(embodiment, None)


def expert_adapter(config) -> ExpertAdapter:
    """The expert adapter of ``config.embodiment`` (imported and built on first use)."""
    name = config.embodiment
    if name not in _REGISTRY:
        raise ValueError(
            f"embodiment={name!r} has no expert adapter: register one with baselines.adapters.register_adapter; "
            f"registered: {tuple(_REGISTRY)}"
        )
    found = _REGISTRY[name]
    if isinstance(found, str):
        module, _, attribute = found.partition(":")
        found = getattr(importlib.import_module(module), attribute)()
        _REGISTRY[name] = found
    return found
