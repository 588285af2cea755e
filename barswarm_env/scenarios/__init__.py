"""Scenarios: what a task puts around the swarm (presets, spawn, static bodies, extra observations,
reward terms, metrics and drawing), one small module per scenario behind one protocol.

``base.Scenario`` is the protocol, ``registry`` maps names to modules (``random``,
``paper_simulation``, ``paper_experiment`` are built in), ``spawn`` holds the default
spawn sampler and pose validation, ``statics`` the static bodies (walls, trunks).
docs/extending-scenarios.md shows how to add one.

The registry imports nothing of barswarm; the scenario modules are imported by it on first use.
"""

from __future__ import annotations

from .base import Scenario
from .registry import make_scenario, register, scenario_class, scenario_names, unregister
from .spawn import (
    LINK_MARGIN,
    SPAWN_ATTEMPTS,
    first_clear_numpy,
    sample_connected_poses,
    sample_poses,
    validate_poses,
)
from .statics import StaticBodies

__all__ = [
    "LINK_MARGIN",
    "SPAWN_ATTEMPTS",
    "Scenario",
    "StaticBodies",
    "first_clear_numpy",
    "make_scenario",
    "register",
    "sample_connected_poses",
    "sample_poses",
    "scenario_class",
    "scenario_names",
    "unregister",
    "validate_poses",
]
