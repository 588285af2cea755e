"""Scenario ``paper_simulation``: the paper's simulation runs (section V), ten bars in a 6 m square.

Both paper runs use 2h = 0.665 m, the default half length. With the unicycle
embodiment, ten aggregated bars rest 0.07-0.08 m apart at b = 0.02, closer than the
robots under their ends can pass (hundreds of robot-robot contacts per episode,
measured); b = 0.1 keeps them clear.
"""

from __future__ import annotations

from .base import Scenario


class PaperSimulation(Scenario):
    """Ten bars in a 6 m square, otherwise the plain aggregation task."""

    preset = {"n_bars": 10, "spawn_size": 6.0}
    embodiment_presets = {"unicycle": {"repulsion": 0.1}}


SCENARIO = PaperSimulation
