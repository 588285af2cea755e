"""Registry of embodiments (robot bodies): name -> the module that defines it, imported on first use.

An embodiment is one ``Embodiment`` (``embodiments.base``): how its world is built, what
an action means and how it becomes drive commands, the block it adds to each agent's
observation, its extra metrics and render extras (its expert adapter is registered on the
baselines side, ``baselines.adapter_registry``). ``bar`` and ``unicycle`` are registered here;
``register`` adds another (docs/extending-embodiments.md). Listing the names imports nothing, so
the construction layer validates ``embodiment=`` without loading pymunk.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .base import Embodiment

#: name -> module path (whose ``EMBODIMENT`` is the instance) or an ``Embodiment`` instance.
_REGISTRY: dict[str, object] = {
    "bar": "barswarm_env.embodiments.bar",
    "unicycle": "barswarm_env.embodiments.unicycle.embodiment",
}
_LOADED: dict[str, Embodiment] = {}


class _Names:
    """Live, read-only view of the registered names (the config's ``choices`` for ``embodiment``)."""

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in _REGISTRY

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(_REGISTRY))

    def __len__(self) -> int:
        return len(_REGISTRY)

    def __repr__(self) -> str:
        return repr(tuple(_REGISTRY))


NAMES = _Names()


def register(name: str, embodiment) -> None:
    """Register ``embodiment`` (an ``Embodiment``, or the path of a module defining ``EMBODIMENT``) as ``name``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"embodiment name {name!r} is invalid: must be an identifier such as 'towed_bar'")
    if name in _REGISTRY:
        raise ValueError(f"embodiment {name!r} is already registered: unregister({name!r}) first")
    if not isinstance(embodiment, str) and getattr(embodiment, "name", None) != name:
        raise ValueError(f"embodiment {embodiment!r} has name {getattr(embodiment, 'name', None)!r}, not {name!r}")
    _REGISTRY[name] = embodiment


def unregister(name: str) -> None:
    """Remove a registered embodiment (for tests that register their own)."""
    _REGISTRY.pop(name, None)
    _LOADED.pop(name, None)


def get(name: str) -> Embodiment:
    """The registered embodiment ``name``, importing its module the first time."""
    found = _LOADED.get(name)
    if found is not None:
        return found
    if name not in NAMES:
        raise ValueError(f"embodiment={name!r} is invalid: must be one of {NAMES}")
    target = _REGISTRY[name]
    found = importlib.import_module(target).EMBODIMENT if isinstance(target, str) else target
    _LOADED[name] = found
    return found


def providing(extra: str) -> list[str]:
    """Names of the registered embodiments that provide the env attribute ``extra`` (for error messages)."""
    return [name for name in tuple(_REGISTRY) if extra in get(name).extras]


