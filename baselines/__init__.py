"""Policies that need no learning: the paper's law (expert) and simple references."""

from .simple import IdlePolicy, PointMassPolicy, RandomPolicy
from .swarm_law import ExpertSettings, SwarmLawPolicy, swarm_law

__all__ = ["ExpertSettings", "IdlePolicy", "PointMassPolicy", "RandomPolicy", "SwarmLawPolicy", "swarm_law"]
