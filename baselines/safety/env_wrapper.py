"""``ShieldedEnv``: a barswarm parallel env whose actions go through the safety filter before the physics.

For training with the filter in the loop: the learner's actions are filtered from the
observations the env last returned, then stepped. Each agent's info gains
``shield_intervened`` (bool), ``shield_change`` (|filtered - proposed|) and
``shield_fallback`` (bool) of that step, so an intervention penalty can be paid from them;
``penalty=W`` pays it here: each agent's reward is the inner env's minus ``W * shield_change``
(``training.core.shield``; 0, the default: the inner env's rewards). The observations and the
episode record are the inner env's (it records the filtered actions, the ones the physics ran).
``reset`` gives every agent the same three entries (not intervened, 0, no fallback), so that
wrappers that read the info layout from the reset (TorchRL's ``PettingZooWrapper``) carry them.
``episode_counts`` holds the episode's agent-steps, interventions and sum of changes so far.
"""

from __future__ import annotations

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from .filter import SafetyFilter
from .settings import ShieldSettings


class ShieldedEnv(BaseParallelWrapper):
    """``env`` (a barswarm ParallelEnv) with every step's actions filtered by ``SafetyFilter``."""

    def __init__(self, env, settings: ShieldSettings | None = None, penalty: float = 0.0):
        super().__init__(env)
        if isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or not 0.0 <= penalty < float("inf"):
            raise ValueError(f"penalty={penalty!r} is invalid: must be a finite number >= 0 (0: no penalty)")
        self.penalty = float(penalty)
        self.safety_filter = SafetyFilter(env, settings)
        self.last_observations: dict | None = None
        self.episode_counts = np.zeros(3)  # agent-steps, interventions, sum of |filtered - proposed|

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.last_observations = obs
        self.episode_counts = np.zeros(3)
        for a in obs:
            infos.setdefault(a, {}).update(shield_intervened=False, shield_change=0.0, shield_fallback=False)
        return obs, infos

    def step(self, actions):
        if self.last_observations is None:
            raise RuntimeError("ShieldedEnv.step() needs an episode: call reset() first")
        agents = list(self.last_observations)
        if not isinstance(actions, dict) or set(actions) != set(agents):
            return self.env.step(actions)  # the inner env names what is wrong with them
        act, step = self.safety_filter.filter_agents(self.last_observations, actions)
        self.episode_counts += (len(agents), np.count_nonzero(step.intervened), step.change.sum())
        obs_next, rewards, terms, truncs, infos = self.env.step(act)
        for k, a in enumerate(agents):
            infos[a].update(
                shield_intervened=bool(step.intervened[k]),
                shield_change=float(step.change[k]),
                shield_fallback=bool(step.fallback[k]),
            )
            if self.penalty and a in rewards:
                rewards[a] -= self.penalty * float(step.change[k])
        self.last_observations = obs_next
        return obs_next, rewards, terms, truncs, infos
