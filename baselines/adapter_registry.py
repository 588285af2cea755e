"""The expert adapter of each embodiment, by the embodiment's name (``BarSwarmConfig.embodiment``).

The env layer never names its experts (it sits below ``baselines``), so a new embodiment registers
its adapter here, one line beside its ``barswarm_env.embodiments.register`` line:
``register_adapter("towed_bar", "my_package.towed:TowedExpert")`` (a ``"module:Class"`` path,
imported on first use, or an ``adapters.ExpertAdapter`` instance).
"""

from __future__ import annotations

from .adapters import ExpertAdapter
from .lazy_registry import LazyRegistry

#: Built-in adapters: embodiment name -> ``"module:Class"``.
BUILTIN: dict[str, str] = {
    "bar": "baselines.adapters:BarExpert",
    "unicycle": "baselines.unicycle:UnicycleExpert",
}
_REGISTRY = LazyRegistry(
    "embodiment", "adapter", "towed_bar", BUILTIN,
    lambda target: isinstance(target, ExpertAdapter), "an ExpertAdapter", resolve=lambda cls: cls(),
)


def register_adapter(embodiment: str, adapter: str | ExpertAdapter) -> None:
    """Register the expert adapter of ``embodiment``: a ``"module:Class"`` path or an ``ExpertAdapter``."""
    _REGISTRY.register(embodiment, adapter)


def unregister_adapter(embodiment: str) -> None:
    """Remove an adapter added with ``register_adapter`` (the built-ins stay)."""
    _REGISTRY.unregister(embodiment)


def expert_adapter(config) -> ExpertAdapter:
    """The expert adapter of ``config.embodiment`` (imported and built on first use)."""
    name = config.embodiment
    if name not in _REGISTRY:
        raise ValueError(
            f"embodiment={name!r} has no expert adapter: register one with "
            f"baselines.adapter_registry.register_adapter; registered: {_REGISTRY.names()}"
        )
    return _REGISTRY.get(name)
