"""Policies by name, for the evaluation and comparison command lines.

``make_policy(name, env, seed)`` builds one; ``POLICIES`` lists the names.
"""

from __future__ import annotations

from .simple import IdlePolicy, PointMassPolicy, RandomPolicy
from .swarm_law import ExpertSettings, SwarmLawPolicy

POLICIES = {
    "expert": "the paper's law (sign-corrected, env's barrier), saturated, with step-size control and clearance guard",
    "orchard_expert": "orchard scenarios: the expert plus trunk barriers and the goal attraction (beyond the paper; "
    "'expert' picks it on an orchard)",
    "expert_bare": "the paper's law (sign-corrected), saturated only",
    "printed_law": "the law as printed in the paper (consensus sign wrong), saturated, clearance-guarded",
    "point_mass": "midpoint-distance aggregation law of the paper's ref. [26]",
    "random": "uniform random actions",
    "idle": "zero actions",
    "pretrained": "the small PPO policy shipped in training/pretrained (needs the train extra: torch, SB3)",
}

DEFAULT_POLICIES = ("expert", "point_mass", "random", "idle")


def make_policy(name: str, env, seed: int = 0):
    if name == "orchard_expert" or (name == "expert" and "trunks" in getattr(env.unwrapped, "scenario_slices", {})):
        from .orchard_expert import OrchardExpertPolicy

        return OrchardExpertPolicy(env)
    if name == "expert":
        return SwarmLawPolicy(env)
    if name == "expert_bare":
        return SwarmLawPolicy(env, ExpertSettings(clearance_guard=False, step_candidates=()))
    if name == "printed_law":
        return SwarmLawPolicy(env, ExpertSettings(printed_sign=True, step_candidates=()))
    if name == "point_mass":
        return PointMassPolicy(env)
    if name == "random":
        return RandomPolicy(env, seed)
    if name == "idle":
        return IdlePolicy(env)
    if name == "pretrained":
        import training  # lazy: torch and SB3 load only when this policy is asked for

        return training.load_policy(training.PRETRAINED_DIR, env=env)
    raise ValueError(f"unknown policy {name!r}: choose from {', '.join(POLICIES)}")
