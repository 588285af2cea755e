"""A set policy reads at most as many neighbour slots as it was trained on: the nearest ones.

The set extractor (``training.sb3.set_policy``) acts on any number of slots, but what it computes is
only fitted where it was trained: a sum pool over 99 slots, or a gate's minimum over 99 slots
(``training.sb3.gate``), is outside what a policy trained on swarms of at most 50 bars (49 slots) has
seen. ``LearnedPolicy`` (``training.sb3.policy``) therefore cuts an observation with more slots than
the run's recorded ``observation.n_slots`` to its first ``n_slots`` slots, which are the nearest
neighbours (the env orders slots by segment distance, nearest first), and keeps the scenario's
blocks after the slots (the orchard's). Observations with at most ``n_slots`` slots pass unchanged.
Each bar still acts on its own observation only: the limit is a sensing range in neighbours, like
the env's ``observed_neighbors``. ``load_policy(path, all_slots=True)`` turns it off.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.observations import NEIGHBOR


def nearest_slots(obs: np.ndarray, own_size: int, tail_width: int, max_slots: int) -> np.ndarray:
    """Observations (n, width) cut to their own block, their first ``max_slots`` slots and their last
    ``tail_width`` entries (the scenario's blocks); unchanged (the same array) if they hold at most
    ``max_slots`` slots. ``ValueError`` if the width is not own block + whole slots + blocks."""
    width = obs.shape[-1]
    n_slots, rest = divmod(width - own_size - tail_width, NEIGHBOR.size)
    if rest or n_slots < 0:
        raise ValueError(
            f"observation width {width} is not own_size={own_size} plus whole slots of {NEIGHBOR.size} "
            f"plus {tail_width} of scenario blocks"
        )
    if n_slots <= max_slots:
        return obs
    kept = obs[..., : own_size + max_slots * NEIGHBOR.size]
    if not tail_width:
        return kept
    return np.concatenate((kept, obs[..., width - tail_width :]), axis=-1)


def extractor_widths(model) -> tuple[int, int]:
    """(own block size, scenario blocks' width) of a set-policy model's extractor."""
    extractor = model.policy.features_extractor
    tail = extractor.tail.width if extractor.tail is not None else 0
    return int(extractor.own_size), int(tail)
