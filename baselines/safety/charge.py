"""An adversarial test policy for the safety filter: every bar charges its nearest observed neighbour.

Each bar drives at full speed straight at the midpoint of its nearest observed neighbour
(slot 0) and turns at full rate, so that without a filter bars collide within a few
steps. With robots (unicycles) that bar motion is carried out by the expert's adapter
(``swarm_law.carry_out``). Registered as ``charge`` in ``baselines.policies``.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.observations import NEIGHBOR

from ..swarm_law import carry_out


class ChargePolicy:
    """Full speed towards the nearest observed neighbour, full turn rate."""

    def __init__(self, env):
        self.env = env
        self.layout = env.unwrapped.obs_layout
        self.config = env.unwrapped.config

    def __call__(self, observations: dict) -> dict:
        agents = list(observations)
        if not agents:
            return {}
        obs = np.stack([observations[a] for a in agents]).astype(float)
        nearest = self.layout.neighbor_block(obs)[:, 0]
        rel = nearest[:, NEIGHBOR.rel_position]
        norm = np.linalg.norm(rel, axis=1, keepdims=True)
        cfg = self.config
        velocity = np.zeros((len(agents), 3))
        velocity[:, :2] = cfg.max_speed * np.where(norm > 0, rel / np.where(norm > 0, norm, 1.0), 0.0)
        velocity[:, 2] = cfg.max_turn_rate
        act = carry_out(velocity, obs, self.layout, cfg)
        return {a: act[k].astype(np.float32) for k, a in enumerate(agents)}
