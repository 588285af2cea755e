"""A test-only embodiment: a bar whose action is a world-frame velocity (docs/extending-embodiments.md).

The whole of a new body: this module plus one ``embodiments.register`` line and, for its
expert, one ``baselines.adapter_registry.register_adapter`` line (``tests/barswarm_env/test_embodiments.py``).
Its bars and actuators are the bar embodiment's
(``BarWorld``, built by the shared ``World.add_bar`` / ``add_actuator``); what changes is
the meaning of an action, ``(vx, vy, omega)`` in the world frame scaled by ``max_speed``
and ``max_turn_rate``, and an own observation block ``heading`` = (sin, cos) of the bar's
physical angle, which the expert adapter needs to turn the law's body-frame velocity
into a world-frame action.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.columns import ANGLE, OMEGA, VX
from barswarm_env.embodiments.bar import BarWorld
from barswarm_env.embodiments.base import Embodiment
from barswarm_env.observations import ObsField
from baselines.adapters import ExpertAdapter

NAME = "world_frame_bar"


class WorldFrameBar(Embodiment):
    name = NAME
    action_fields = ("vx", "vy", "omega")
    observation_fields = (ObsField("heading", 2, -1.0, 1.0, "(sin, cos) of the bar's physical angle"),)
    extras = {"headings": lambda body_state, cfg: body_state.copy()}

    def make_world(self, cfg):
        return BarWorld(cfg)

    def commands(self, act, state, world, backend) -> bool:
        if not np.isfinite(act).all():
            return False
        cfg, write, n = world.config, world.command_buffer, len(act)
        scale = np.array((cfg.max_speed, cfg.max_speed, cfg.max_turn_rate))
        write[:n] = state[:, VX : OMEGA + 1]
        write[n:] = np.clip(act, -1.0, 1.0) * scale
        return True

    def observe(self, world, state, obs, layout, cfg):
        angle = state[:, ANGLE]
        obs[:, layout.heading] = np.column_stack((np.sin(angle), np.cos(angle)))
        return angle

    def metrics(self, body_state, cfg):
        return {"mean_heading": float(np.mean(body_state))}


class WorldFrameExpert(ExpertAdapter):
    """Rotate the law's body-frame velocity into the world frame by the observed heading."""

    def actions(self, velocity, obs, layout, config, settings):
        sin, cos = obs[:, layout.heading].astype(float).T
        vx = cos * velocity[:, 0] - sin * velocity[:, 1]
        vy = sin * velocity[:, 0] + cos * velocity[:, 1]
        scale = np.array((config.max_speed, config.max_speed, config.max_turn_rate))
        return np.column_stack((vx, vy, velocity[:, 2])) / scale


EMBODIMENT = WorldFrameBar()
