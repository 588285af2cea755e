"""Scenarios: what a task puts around the swarm (presets, spawn, static bodies, extra observations,
reward terms, metrics and drawing), one small module per scenario behind one protocol.

``base.Scenario`` is the protocol, ``registry`` maps names to modules (``random``,
``paper_simulation``, ``paper_experiment`` are built in), ``spawn`` holds the default
spawn sampler and pose validation, ``statics`` the static bodies (walls, trunks).
docs/extending-scenarios.md shows how to add one.

Names are resolved lazily (PEP 562) so that ``config`` can import the registry
without loading the scenario modules (which import ``config``).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Scenario": "base",
    "make_scenario": "base",
    "StaticBodies": "statics",
    "register": "registry",
    "unregister": "registry",
    "scenario_class": "registry",
    "scenario_names": "registry",
    "sample_poses": "spawn",
    "sample_connected_poses": "spawn",
    "validate_poses": "spawn",
    "first_clear_numpy": "spawn",
    "SPAWN_ATTEMPTS": "spawn",
    "LINK_MARGIN": "spawn",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
