"""Scenario ``paper_experiment``: the paper's robot experiment (section V), three bars in a 3 m square."""

from __future__ import annotations

from .base import Scenario


class PaperExperiment(Scenario):
    """Three bars in a 3 m square, otherwise the plain aggregation task."""

    preset = {"n_bars": 3, "spawn_size": 3.0}


SCENARIO = PaperExperiment
