"""Registers the ``pretrained`` policy (the small PPO model in ``training/pretrained``) with ``baselines.policies``.

Imported by ``import training`` and named by the ``barswarm.policies`` entry point, so that
``barswarm-eval --policies pretrained`` finds it without ``baselines`` importing ``training``.
Torch and SB3 load only when the policy is built.
"""

from __future__ import annotations

from pathlib import Path

from baselines.policies import register_policy

#: The small model shipped with the package (``make_policy("pretrained", env)``).
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"


def make_pretrained(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_DIR, env=env)


register_policy(
    "pretrained",
    "the small PPO policy shipped in training/pretrained (needs the train extra: torch, SB3)",
    make_pretrained,
)
