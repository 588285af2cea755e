"""Old module path of ``SetFeaturesExtractor``, kept for unpickling (``training.sb3.set_policy`` is its home).

``training/pretrained_set/model.zip`` and set-policy runs saved before the trainers had
their own packages name the class ``training.set_policy.SetFeaturesExtractor`` in the
cloudpickle of their ``policy_kwargs``; SB3's own ``PPO.load`` unpickles it by that path
(barswarm's loaders rebuild it from ``config.json`` instead). New code imports
``training.sb3.set_policy``.
"""

from __future__ import annotations

from .sb3.set_policy import SetFeaturesExtractor

__all__ = ["SetFeaturesExtractor"]
