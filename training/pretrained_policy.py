"""Registers the shipped policies with ``baselines.policies``.

* ``pretrained``: the small PPO MLP in ``training/pretrained`` (10 bars, 9 neighbour slots);
* ``pretrained_set``: the set policy in ``training/pretrained_set`` (``training.sb3.set_policy``),
  which acts with any number of neighbour slots, so at any swarm size (docs/set-policy.md).

Imported by ``import training`` and named by the ``barswarm.policies`` entry point, so that
``barswarm-eval --policies pretrained,pretrained_set`` finds them without ``baselines``
importing ``training``. Torch and SB3 load only when a policy is built.
"""

from __future__ import annotations

from pathlib import Path

from baselines.policies import register_policy

#: The small model shipped with the package (``make_policy("pretrained", env)``).
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
#: The set policy shipped with the package (``make_policy("pretrained_set", env)``).
PRETRAINED_SET_DIR = Path(__file__).resolve().parent / "pretrained_set"


def make_pretrained(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_DIR, env=env)


def make_pretrained_set(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_SET_DIR, env=env)


register_policy(
    "pretrained",
    "the small PPO policy shipped in training/pretrained (needs the train extra: torch, SB3)",
    make_pretrained,
)
register_policy(
    "pretrained_set",
    "the set policy shipped in training/pretrained_set: any swarm size (needs the train extra: torch, SB3)",
    make_pretrained_set,
)
