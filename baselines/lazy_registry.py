"""``LazyRegistry``: name -> target, where a target is a ``"module:Name"`` path imported on first use or an object.

The experts of the scenarios (``experts``) and the adapters of the embodiments
(``adapter_registry``) are both such registries: built-in entries that cannot be removed,
registered ones that can, names that are identifiers, and paths resolved once.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


class LazyRegistry:
    """Entries of one kind (``what``: "expert", "adapter") keyed by the name of a ``key`` ("scenario", ...)."""

    def __init__(
        self,
        key: str,
        what: str,
        example: str,
        builtin: dict[str, str],
        accepts: Callable[[Any], bool],
        accepted: str,
        resolve: Callable[[Any], Any] = lambda found: found,
    ):
        self.key, self.what, self.example = key, what, example
        self.builtin = dict(builtin)
        self.accepts, self.accepted, self.resolve = accepts, accepted, resolve
        self._entries: dict[str, Any] = dict(builtin)

    def __contains__(self, name) -> bool:
        return name in self._entries

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def register(self, name: str, target) -> None:
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"{self.key} name {name!r} is invalid: must be an identifier such as {self.example!r}")
        if isinstance(target, str):
            if target.count(":") != 1:
                raise ValueError(f"{self.what} path {target!r} is invalid: must be 'module:Class'")
        elif not self.accepts(target):
            raise TypeError(f"{self.what} of {name!r} must be a 'module:Class' path or {self.accepted}, got {target!r}")
        self._entries[name] = target

    def unregister(self, name: str) -> None:
        if name in self.builtin:
            raise ValueError(f"the {self.what} of {self.key} {name!r} is built in and cannot be unregistered")
        self._entries.pop(name, None)

    def get(self, name: str):
        """The entry of ``name``, its path imported (and ``resolve``d) on first use; KeyError if none."""
        found = self._entries[name]
        if isinstance(found, str):
            module, _, attribute = found.partition(":")
            found = self.resolve(getattr(importlib.import_module(module), attribute))
            self._entries[name] = found
        return found
