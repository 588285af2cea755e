"""Test-only scenario ``walled_square``: the bars inside a square of four static walls.

The whole scenario is this module plus one registry line, ``register("walled_square",
WalledSquare)`` (tests/barswarm_env/test_scenarios.py does it in a fixture). It uses every hook a
task with obstacles needs: a preset, static bodies, an observation block with a named
slice, a metric and (through the base class) the drawing of the walls.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.scenarios import Scenario, StaticBodies

#: Half thickness of a wall (m).
WALL_RADIUS = 0.05


class WalledSquare(Scenario):
    """Four walls around the spawn square, ``spawn_gap`` beyond the farthest a spawned bar can reach."""

    preset = {"n_bars": 4, "spawn_size": 2.0}
    observation_fields = {"wall_clearance": 1}

    def wall_axis(self) -> float:
        """Half side (m) of the square through the walls' axes."""
        cfg = self.config
        return 0.5 * cfg.spawn_size + float(np.max(cfg.half_lengths)) + cfg.spawn_gap + WALL_RADIUS

    def static_bodies(self, rng):
        c = self.wall_axis()
        corners = np.array([(-c, -c), (c, -c), (c, c), (-c, c)])
        return StaticBodies(corners, np.roll(corners, -1, axis=0), WALL_RADIUS)

    def clearance(self, swarm) -> np.ndarray:
        """(N,) gap (m) between each bar's surface and the nearest wall's."""
        d = self.statics.axis_distances(swarm.poses, self.config.half_lengths) - self.statics.radius
        return d.min(axis=1) - self.config.bar_radius

    def observation_block(self, swarm):
        return self.clearance(swarm)[:, None]

    def metrics(self, swarm):
        return {**super().metrics(swarm), "min_wall_clearance": float(self.clearance(swarm).min())}


SCENARIO = WalledSquare
