"""The ``bar`` embodiment: each agent a rigid bar driven by its own bounded velocity actuator.

Action ``(forward, sideways, turn)`` in [-1, 1]^3, in the bar's own frame (x along the
bar towards end B), scaled by ``max_speed`` and ``max_turn_rate``: the world velocity
a kinematic control body is given at the start of the control period, which drags the
bar through ``World.add_actuator`` (``max_force``, ``max_torque``). No extra observation.

Body order for pymunk's batch API: bars (N), then their control bodies (N).
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as batch

from ..config import BarSwarmConfig
from ..physics import World
from .base import Embodiment


class BarWorld(World):
    """Rigid bars, each driven by its own velocity actuator (``embodiment="bar"``)."""

    def __init__(self, config: BarSwarmConfig):
        super().__init__(config)
        self.bars: list[pymunk.Body] = [self.add_bar(k, float(h)) for k, h in enumerate(config.half_lengths)]
        self.controls = [self.add_actuator(bar, config.max_force, config.max_torque) for bar in self.bars]
        self._write_buffer = batch.Buffer()
        self._write = np.zeros((2 * self.n, 3))
        self._write_buffer.set_float_buf(self._write)

    def set_poses(self, poses: np.ndarray) -> None:
        """Place every bar at ``poses`` (N, 3), at rest, with contact records cleared."""
        for body, control, (x, y, theta) in zip(self.bars, self.controls, poses):
            for b in (body, control):
                b.position = (float(x), float(y))
                b.angle = float(theta)
                b.velocity = (0.0, 0.0)
                b.angular_velocity = 0.0
            self.space.reindex_shapes_for_body(body)
        self.clear_contacts()

    @property
    def command_buffer(self) -> np.ndarray:
        """(2N, 3) velocities written to every body by ``advance``: bars' rows first, then control bodies'."""
        return self._write

    def advance(self) -> None:
        """Write ``command_buffer`` to the bodies and run the control period's physics steps."""
        self.write(self._write_buffer)
        self.step_events.clear()
        h = self.config.physics_dt
        for _ in range(self.config.substeps):
            self.physics_step(h)


class Bar(Embodiment):
    name = "bar"
    action_fields = ("forward", "sideways", "turn")
    world_bytes_per_bar = 8_000

    def check_config(self, cfg: BarSwarmConfig) -> None:
        """The bars' own actuator rules (docs/physics-guarantees.md): bounded translation per physics
        step (``max_step_translation``) and a gear that holds the bar against its pivot (``torque_hold``)."""
        translation = math.sqrt(2.0) * cfg.max_speed * cfg.physics_dt
        if translation > cfg.max_step_translation * cfg.bar_radius:
            raise ValueError(
                f"max_speed={cfg.max_speed!r}, dt={cfg.dt!r}, substeps={cfg.substeps!r} are invalid together: a "
                f"bar's midpoint may travel {translation:.4g} m per physics step, more than max_step_translation * "
                f"bar_radius = {cfg.max_step_translation!r} * {cfg.bar_radius!r}; need sqrt(2) * max_speed * dt / "
                "substeps <= max_step_translation * bar_radius (raise substeps or lower max_speed)"
            )
        hold = cfg.torque_hold * cfg.max_force * cfg.longest_half_length
        if cfg.max_torque < hold:
            raise ValueError(
                f"max_torque={cfg.max_torque!r} is invalid with max_force={cfg.max_force!r}: must be at least "
                f"torque_hold * max_force * max(half_length) = {cfg.torque_hold!r} * {cfg.max_force!r} * "
                f"{cfg.longest_half_length!r} = {hold:.4g}, or contacts spin bars into each other "
                "(raise max_torque or lower max_force)"
            )

    def make_world(self, cfg: BarSwarmConfig) -> BarWorld:
        return BarWorld(cfg)

    def commands(self, act, state, world, backend) -> bool:
        # the backend's compiled (or numpy) body-to-world conversion: bars' rows, then the controls'
        return backend.commands(act, state, world.command_buffer)


EMBODIMENT = Bar()
