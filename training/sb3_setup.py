"""Old module path of ``LinearSchedule``, kept for unpickling (``training.sb3.setup`` is its home).

SB3 runs saved before the trainers had their own packages (``training/pretrained_set/model.zip``
among them) name the class ``training.sb3_setup.LinearSchedule`` in the cloudpickles of their
``learning_rate`` and ``lr_schedule``; SB3's own ``PPO.load`` unpickles them by that path
(barswarm's loaders replace them). New code imports ``training.sb3.setup``.
"""

from __future__ import annotations

from .sb3.setup import LinearSchedule

__all__ = ["LinearSchedule"]
