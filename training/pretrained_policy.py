"""Registers the shipped policies with ``baselines.policies``.

* ``pretrained``: the small PPO MLP in ``training/pretrained`` (10 bars, 9 neighbour slots);
* ``pretrained_set``: the set policy in ``training/pretrained_set`` (``training.sb3.set_policy``),
  which acts with any number of neighbour slots, so at any swarm size (docs/set-policy.md);
* ``pretrained_fast``: a copy of that set policy in ``training/pretrained_fast`` whose fast
  translations are stretched to the action box's edge (``training.sb3.box_edge``, threshold in its
  ``box_edge.json``), meant to wear the safety filter (``pretrained_fast+shield``).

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
#: The box-edge set policy (``make_policy("pretrained_fast", env)``): its run files and ``box_edge.json``.
PRETRAINED_FAST_DIR = Path(__file__).resolve().parent / "pretrained_fast"


def make_pretrained(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_DIR, env=env)


def make_pretrained_set(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_SET_DIR, env=env)


def make_pretrained_fast(env, seed: int = 0):
    from .loading import load_policy
    from .sb3.box_edge import BoxEdgePolicy, load_threshold

    return BoxEdgePolicy(load_policy(PRETRAINED_FAST_DIR, env=env), load_threshold(PRETRAINED_FAST_DIR), env)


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
register_policy(
    "pretrained_fast",
    "the set policy of training/pretrained_fast, its fast translations stretched to the action box's edge "
    "(training.sb3.box_edge); meant to wear the safety filter: pretrained_fast+shield (needs torch, SB3)",
    make_pretrained_fast,
)
