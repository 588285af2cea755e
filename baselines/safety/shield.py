"""``shielded(policy, env)``: any policy wearing the safety filter, with its intervention counts.

A shielded policy calls the wrapped ``policy(observations) -> actions`` and passes the
actions through ``SafetyFilter`` before returning them. It keeps, per step, what the
filter did (``last``: a ``FilterStep``) and, since it was built or ``reset_stats`` was
called, the counts that ``episode_metrics`` turns into the evaluation's metrics:

* ``intervention_rate``: agent-steps whose action the filter changed / agent-steps;
* ``intervention_size``: mean |a_filtered - a_proposed| over the changed agent-steps (0 if none);
* ``fallback_rate``: agent-steps stopped because no feasible action existed / agent-steps.

The evaluation builds one policy per episode, so there these are per-episode metrics.
"""

from __future__ import annotations

import numpy as np

from .filter import SafetyFilter
from .settings import ShieldSettings

#: Metrics ``episode_metrics`` reports (the evaluation tables' names).
SHIELD_METRICS = ("intervention_rate", "intervention_size", "fallback_rate")


class ShieldedPolicy:
    """``policy`` whose actions go through ``SafetyFilter(env, settings)``."""

    def __init__(self, policy, env, settings: ShieldSettings | None = None):
        if not callable(policy):
            raise TypeError(f"policy={policy!r} is invalid: must be a callable observations -> actions")
        self.policy = policy
        self.filter = SafetyFilter(env, settings)
        self.last = None
        self.reset_stats()

    def reset_stats(self) -> None:
        self.agent_steps = 0
        self.interventions = 0
        self.fallbacks = 0
        self.total_change = 0.0

    def __call__(self, observations: dict) -> dict:
        actions = self.policy(observations)
        if not observations:
            return actions
        filtered, step = self.filter.filter_agents(observations, actions)
        self.last = step
        self.agent_steps += len(observations)
        self.interventions += int(step.intervened.sum())
        self.fallbacks += int(step.fallback.sum())
        self.total_change += float(step.change.sum())
        changed = step.intervened
        return {a: (np.asarray(x, dtype=np.float32) if changed[k] else x) for k, (a, x) in enumerate(filtered.items())}

    def episode_metrics(self) -> dict[str, float]:
        steps = max(self.agent_steps, 1)
        size = self.total_change / self.interventions if self.interventions else 0.0
        return {
            "intervention_rate": self.interventions / steps,
            "intervention_size": size,
            "fallback_rate": self.fallbacks / steps,
        }


def shielded(policy, env=None, settings: ShieldSettings | None = None) -> ShieldedPolicy:
    """``policy`` wearing the safety filter of ``env`` (default: the policy's own ``env`` or ``_env``)."""
    if env is None:
        env = getattr(policy, "env", None) or getattr(policy, "_env", None)
        if env is None:
            raise TypeError(
                f"shielded({type(policy).__name__}) needs the env: the policy has no 'env' attribute; "
                "call shielded(policy, env)"
            )
    return ShieldedPolicy(policy, env, settings)
