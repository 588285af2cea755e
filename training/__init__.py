"""Stable-Baselines3 training on barswarm: parameter-sharing VecEnv, PPO/SAC, behaviour cloning, comparison.

``import training`` stays light (no torch, no SB3); ``training.load_policy(path)``
imports them when called. Modules: ``vec_env`` (the adapter), ``train`` (CLI),
``imitation`` (expert demonstrations, behaviour cloning), ``compare`` (CLI),
``policy`` (a saved model as a ``policy(observations) -> actions`` callable),
``pretrained_policy`` (the shipped models, registered as the ``pretrained`` and
``pretrained_set`` policies).
"""

from __future__ import annotations

from .loading import load_policy
from .pretrained_policy import PRETRAINED_DIR, PRETRAINED_SET_DIR  # also registers both with baselines.policies

__all__ = ["PRETRAINED_DIR", "PRETRAINED_SET_DIR", "load_policy"]
