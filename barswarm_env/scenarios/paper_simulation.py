"""Scenario ``paper_simulation``: the paper's simulation runs (section V), ten bars in a 6 m square.

Both paper runs use 2h = 0.665 m, the default half length. With the unicycle
embodiment the preset raises the repulsion to b = 0.1, so that aggregated bars rest far
enough apart for the robots under their ends to pass each other (docs/environment.md).
"""

from __future__ import annotations

from .base import Scenario


class PaperSimulation(Scenario):
    """Ten bars in a 6 m square, otherwise the plain aggregation task."""

    preset = {"n_bars": 10, "spawn_size": 6.0}
    embodiment_presets = {"unicycle": {"repulsion": 0.1}}


SCENARIO = PaperSimulation
