"""The expert adapter of each embodiment, by the embodiment's name (``BarSwarmConfig.embodiment``).

The env layer never names its experts (it sits below ``baselines``), so a new embodiment registers
its adapter here, one line beside its ``barswarm_env.embodiments.register`` line:
``register_adapter("towed_bar", "my_package.towed:TowedExpert")`` (a ``"module:Class"`` path,
imported on first use, or an ``adapters.ExpertAdapter`` instance).
"""

from __future__ import annotations

import importlib

from .adapters import ExpertAdapter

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
            f"embodiment={name!r} has no expert adapter: register one with "
            f"baselines.adapter_registry.register_adapter; registered: {tuple(_REGISTRY)}"
        )
    found = _REGISTRY[name]
    if isinstance(found, str):
        module, _, attribute = found.partition(":")
        found = getattr(importlib.import_module(module), attribute)()
        _REGISTRY[name] = found
    return found
