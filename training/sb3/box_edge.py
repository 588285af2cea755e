"""A policy whose fast translations are stretched to the action box's edge: ``BoxEdgePolicy``.

A bar's action is a body-frame command in the box [-1, 1]^3: ``forward`` and ``sideways`` each
up to ``max_speed``, ``turn`` up to ``max_turn_rate``. The expert saturates the *norm* of its
translation at ``max_speed`` (``baselines.swarm_law.saturation_scale``) and so never uses the
box's corners, where a bar moves at up to sqrt(2) ``max_speed``; a policy cloned from it does
much the same. ``BoxEdgePolicy(policy, threshold)`` keeps every action of ``policy`` whose
translation is slower than ``threshold`` (a fraction of ``max_speed``) and stretches the others,
in the same direction, until one component reaches the box's edge (the turn is kept):

    v' = v / max(|v_forward|, |v_sideways|)   if ||v|| >= threshold, else v

So near its neighbours and at rest the policy acts as it was trained; when it asks for (nearly)
full speed it gets up to the box's limit. It makes no safety claim of its own: it is meant to
wear the safety filter (``baselines.safety.shielded``; ``+shield`` in the evaluation CLIs),
which keeps contacts away whatever the speed (docs/safety-filter.md).

``pretrained_fast`` (``training.pretrained_policy``) is the shipped set policy in
``training/pretrained_fast`` with the threshold recorded in its ``box_edge.json`` (``load_threshold``).
"""

from __future__ import annotations

import json
import math
import numbers
from pathlib import Path

import numpy as np

#: File of a run directory that holds its threshold: {"threshold": t, ...}.
EDGE_FILE = "box_edge.json"
#: The action fields that ``BoxEdgePolicy`` stretches (the bar embodiment's translation).
TRANSLATION = ("forward", "sideways")


def check_threshold(threshold) -> float:
    """``threshold`` as a float; ``TypeError``/``ValueError`` unless it is a number in (0, 1]."""
    if isinstance(threshold, bool) or not isinstance(threshold, numbers.Real):
        raise TypeError(f"threshold={threshold!r} is invalid: must be a number in (0, 1]")
    if not math.isfinite(threshold) or not 0 < threshold <= 1:
        raise ValueError(f"threshold={threshold!r} is invalid: must be in (0, 1] (a fraction of max_speed)")
    return float(threshold)


class BoxEdgePolicy:
    """``policy`` (observations -> actions) with its translations of norm >= ``threshold`` stretched to the box."""

    def __init__(self, policy, threshold: float, env):
        if not callable(policy):
            raise TypeError(f"policy={policy!r} is invalid: must be a callable observations -> actions")
        self.policy = policy
        self.threshold = check_threshold(threshold)
        self.env = env
        fields = env.unwrapped.embodiment.action_fields
        if not set(TRANSLATION) <= set(fields):
            raise ValueError(
                f"embodiment {env.unwrapped.config.embodiment!r} has the actions {fields}: BoxEdgePolicy stretches "
                f"{' and '.join(TRANSLATION)} (the bar embodiment's)"
            )
        self.columns = [fields.index(name) for name in TRANSLATION]

    def __call__(self, observations: dict) -> dict:
        actions = self.policy(observations)
        if not actions:
            return actions
        agents = list(actions)
        act = np.clip(np.stack([actions[a] for a in agents]).astype(np.float32), -1.0, 1.0)
        move = act[:, self.columns]
        largest = np.abs(move).max(axis=1)
        fast = (np.linalg.norm(move, axis=1) >= self.threshold) & (largest > 0)
        act[np.ix_(fast, self.columns)] = move[fast] / largest[fast, None]
        return dict(zip(agents, act))


def load_threshold(run_dir) -> float:
    """The threshold recorded in ``run_dir``/``EDGE_FILE``; ``ValueError`` naming the file when missing or bad."""
    path = Path(run_dir) / EDGE_FILE
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None
    if not isinstance(record, dict) or "threshold" not in record:
        raise ValueError(f"{path} is invalid: must be a JSON object with a 'threshold'")
    try:
        return check_threshold(record["threshold"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None
