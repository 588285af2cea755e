"""Registers the shipped policies with ``baselines.policies``.

* ``pretrained``: the shipped policy, the set policy in ``training/pretrained_set``
  (``training.sb3.set_policy``), which acts with any number of neighbour slots, so at any swarm size
  (docs/set-policy.md). One policy replaces the MLP and the set policy (issue 22 allows it), and
  both earlier names stay loadable:
* ``pretrained_set``: the same folder under its own name (no copy: a retrained set policy is both);
* ``pretrained_mlp``: the fixed-size MLP baseline in ``training/pretrained_mlp`` (10 bars, 9 neighbour
  slots), which does not meet issue 22's safety row without the filter (docs/training.md);
* ``pretrained_fast``: a copy of the earlier, ungated set policy (before ``--set-gate``) in
  ``training/pretrained_fast`` whose fast translations are stretched to the action box's edge
  (``training.sb3.box_edge``, threshold in its ``box_edge.json``), meant to wear the safety filter
  (``pretrained_fast+shield``).

Imported by ``import training`` and named by the ``barswarm.policies`` entry point, so that
``barswarm-eval --policies pretrained,pretrained_mlp`` finds them without ``baselines``
importing ``training``. Torch and SB3 load only when a policy is built.
"""

from __future__ import annotations

from pathlib import Path

from baselines.policies import register_policy

#: The set policy shipped with the package (``make_policy("pretrained", env)`` and ``"pretrained_set"``).
PRETRAINED_SET_DIR = Path(__file__).resolve().parent / "pretrained_set"
#: The fixed-size MLP baseline shipped with the package (``make_policy("pretrained_mlp", env)``).
PRETRAINED_MLP_DIR = Path(__file__).resolve().parent / "pretrained_mlp"
#: The box-edge set policy (``make_policy("pretrained_fast", env)``): its run files and ``box_edge.json``.
PRETRAINED_FAST_DIR = Path(__file__).resolve().parent / "pretrained_fast"


def make_pretrained_set(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_SET_DIR, env=env)


def make_pretrained_mlp(env, seed: int = 0):
    from .loading import load_policy

    return load_policy(PRETRAINED_MLP_DIR, env=env)


def make_pretrained_fast(env, seed: int = 0):
    from .loading import load_policy
    from .sb3.box_edge import BoxEdgePolicy, load_threshold

    return BoxEdgePolicy(load_policy(PRETRAINED_FAST_DIR, env=env), load_threshold(PRETRAINED_FAST_DIR), env)


register_policy(
    "pretrained",
    "the shipped policy: the set policy of training/pretrained_set (the same as pretrained_set), any swarm size "
    "(needs the train extra: torch, SB3)",
    make_pretrained_set,
)
register_policy(
    "pretrained_set",
    "the set policy shipped in training/pretrained_set (what pretrained loads): any swarm size "
    "(needs the train extra: torch, SB3)",
    make_pretrained_set,
)
register_policy(
    "pretrained_mlp",
    "the fixed-size MLP baseline shipped in training/pretrained_mlp: 10 bars only, touches without the filter "
    "(needs the train extra: torch, SB3)",
    make_pretrained_mlp,
)
register_policy(
    "pretrained_fast",
    "the set policy of training/pretrained_fast, its fast translations stretched to the action box's edge "
    "(training.sb3.box_edge); meant to wear the safety filter: pretrained_fast+shield (needs torch, SB3)",
    make_pretrained_fast,
)
