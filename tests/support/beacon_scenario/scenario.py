"""The ``beacon`` scenario: aggregation as ``random``, plus the distance from the swarm's centroid to a beacon."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from barswarm_env.scenarios.base import Scenario

from .params import BeaconParams


class Beacon(Scenario):
    params: ClassVar[type] = BeaconParams

    @classmethod
    def check_config(cls, cfg) -> None:
        if cfg.arrival_radius < cfg.bar_radius:
            raise ValueError(
                f"arrival_radius={cfg.arrival_radius!r} is invalid with bar_radius={cfg.bar_radius!r}: must be at "
                "least bar_radius"
            )

    def metrics(self, swarm) -> dict[str, float]:
        cfg = self.config
        distance = float(np.hypot(*(swarm.position.mean(axis=0) - (cfg.beacon_x, cfg.beacon_y))))
        return {**super().metrics(swarm), "beacon_distance": distance, "arrived": float(distance <= cfg.arrival_radius)}


SCENARIO = Beacon
