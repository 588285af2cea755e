"""Training on barswarm: three trainers on one shared core, and the loader of what they save.

``import training`` stays light (no torch, no SB3); ``training.load_policy(path)``
imports a trainer's loader when called. The layout:

* ``core``: what every trainer shares (arguments as dataclasses, run folders and their
  plan, env seeds, package versions, the observation-layout check of a loaded policy);
* ``sb3``: Stable-Baselines3 (parameter-sharing VecEnv, PPO/SAC, behaviour cloning,
  DAgger, the set policy, the SB3 loader), command ``python -m training.train``;
* ``rllib``: Ray RLlib (one shared PPO policy), command ``python -m training.rllib_train``;
* ``benchmarl``: BenchMARL and TorchRL's env adapter, command ``python -m training.benchmarl_run``.

Each trainer imports only the core (``tests/training/test_training_layers.py``). Above them:
``loading`` (``load_policy``: any trainer's run), ``compare`` (``python -m training.compare``),
``pretrained_policy`` (the shipped models, registered as the ``pretrained`` policy, the set
policy also named ``pretrained_set``, and the MLP baseline ``pretrained_mlp``); ``train``,
``rllib_train`` and ``benchmarl_run`` are the documented commands' entry modules; ``set_policy``
and ``sb3_setup`` keep the paths that the shipped models' pickles name (``training/pretrained_set/model.zip``).
"""

from __future__ import annotations

from .loading import load_policy
from .pretrained_policy import PRETRAINED_MLP_DIR, PRETRAINED_SET_DIR  # also registers them with baselines.policies

__all__ = ["PRETRAINED_MLP_DIR", "PRETRAINED_SET_DIR", "load_policy"]
