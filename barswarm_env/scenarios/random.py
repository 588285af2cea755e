"""Scenario ``random``: the plain aggregation task with the config's own defaults (no overrides)."""

from __future__ import annotations

from .base import Scenario


class RandomScenario(Scenario):
    """Bars scattered uniformly in the ``spawn_size`` square; nothing else in the world."""


SCENARIO = RandomScenario
