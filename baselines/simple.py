"""Reference policies that need no learning: random, idle, and the point-mass law.

The point-mass law is the classical aggregation law of the paper's reference
[26]: the same potential a r^2 / 2 + b / r, but on the midpoint distance
r_ij = ||p_i - p_j|| instead of the segment distance, so bars are treated as
points (plus the same angular consensus). Against the expert it shows what the
segment distance buys: point-mass bars ignore their length and collide.
All policies share the expert's call convention: ``policy(observations) -> actions``.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.metrics import consensus_torque, pair_force
from barswarm_env.observations import NEIGHBOR

from .adapter_registry import expert_adapter
from .swarm_law import ExpertSettings, carry_out, saturation_scale


class RandomPolicy:
    """Uniform random actions from the agents' action space, seeded.

    One draw of (agents, action size) per call: the numbers, in the agents' order, that one draw per
    agent gives (numpy's generator fills the array row after row).
    """

    def __init__(self, env, seed: int | None = None):
        self.env = env
        self.rng = np.random.default_rng(seed)

    def __call__(self, observations: dict) -> dict:
        if not observations:
            return {}
        space = self.env.action_space(next(iter(observations)))
        draws = self.rng.uniform(space.low, space.high, size=(len(observations), *space.shape))
        return dict(zip(observations, draws.astype(np.float32)))


class IdlePolicy:
    """Zero action: bars hold still."""

    def __init__(self, env):
        self.env = env

    def __call__(self, observations: dict) -> dict:
        if not observations:
            return {}
        shape = self.env.action_space(next(iter(observations))).shape
        return dict(zip(observations, np.zeros((len(observations), *shape), dtype=np.float32)))


class PointMassPolicy:
    """Aggregation law on midpoint distance (paper ref. [26]), saturated like the expert."""

    def __init__(self, env, settings: ExpertSettings = ExpertSettings()):
        base = getattr(env, "unwrapped", env)
        self.config = base.config
        self.layout = base.obs_layout
        self.settings = settings

    def __call__(self, observations: dict) -> dict:
        agents = list(observations)
        if not agents:
            return {}
        cfg = self.config
        obs = np.stack([observations[a] for a in agents]).astype(float)
        nb = self.layout.neighbor_block(obs)
        present = nb[..., NEIGHBOR.present][..., 0] > 0.5
        rel = nb[..., NEIGHBOR.rel_position]  # p_j - p_i in own frame
        r = np.where(present, np.linalg.norm(rel, axis=-1), 1.0)
        force = np.where(present, pair_force(r, cfg.attraction, cfg.repulsion), 0.0)
        velocity = np.zeros((len(agents), 3))
        velocity[:, :2] = np.einsum("nk,nkc->nc", force / r, rel)  # -grad_p of the pair term
        sin, cos = nb[..., NEIGHBOR.rel_orientation][..., 0], nb[..., NEIGHBOR.rel_orientation][..., 1]
        torque = consensus_torque(np.arctan2(sin, cos), cfg.consensus_gain, cfg.consensus)
        velocity[:, 2] = np.where(present, torque, 0.0).sum(axis=-1)
        velocity *= expert_adapter(cfg).law_gain(self.settings)  # slowed like the expert for its body
        velocity *= saturation_scale(velocity, cfg.max_speed, cfg.max_turn_rate)[:, None]
        act = carry_out(velocity, obs, self.layout, cfg, self.settings)
        return {a: act[k].astype(np.float32) for k, a in enumerate(agents)}
