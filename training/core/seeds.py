"""Env seeds of training episodes, one scheme for the SB3 (``training.train``) and RLlib trainers.

* ``--seed s`` trains on env seeds from ``train_seed_base(s) = (s + 1) * TRAIN_SEED_BLOCK``;
  demonstrations start at ``demo_seed_base(s) = (s + 0.5) * TRAIN_SEED_BLOCK``; held-out
  evaluation seeds stay below ``TRAIN_SEED_BLOCK / 2``.
* A run steps ``n_slots`` env copies at once. Episode ``e`` of copy ``slot`` starts from
  ``reset(seed=episode_seed(base, slot, e, n_slots)) = base + slot + e * n_slots``: every
  (copy, episode) pair has its own seed, and a run's seeds form one range from ``base``.
  ``training.sb3.vec_env.BarSwarmVecEnv`` numbers its copies 0..M-1.
* A resumed segment starts from ``segment_base(seed, rollouts)``: the seed after every
  training seed of the segments before (their [first, last] ranges from ``config.json``).
* RLlib: the copies are the sub-envs of the sampling env runners (``rllib_slot``).
  RLlib itself would seed sub-env ``i`` of env runner ``k`` once, with ``seed + k + i``
  (and let later episodes continue that env's generator), so with several runners and
  several sub-envs per runner two sub-envs got the same seed and replayed the same
  episodes; ``training.rllib.env`` resets every episode from ``EpisodeSeeds`` instead.
"""

from __future__ import annotations

import operator

TRAIN_SEED_BLOCK = 1_000_000
"""Training episodes of ``--seed s`` start from env seed ``(s + 1) * TRAIN_SEED_BLOCK``; demonstrations
from ``(s + 0.5) * TRAIN_SEED_BLOCK``. Held-out evaluation seeds stay below ``TRAIN_SEED_BLOCK / 2``."""


def train_seed_base(seed: int) -> int:
    return (seed + 1) * TRAIN_SEED_BLOCK


def demo_seed_base(seed: int) -> int:
    return seed * TRAIN_SEED_BLOCK + TRAIN_SEED_BLOCK // 2


def _check_int(name: str, value, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise TypeError(f"{name}={value!r} is invalid: expected an integer")
    value = operator.index(value)
    if value < low or high is not None and value >= high:
        allowed = f">= {low}" if high is None else f"in {low}..{high - 1}"
        raise ValueError(f"{name}={value} is invalid: must be {allowed}")
    return value


def episode_seed(base: int, slot: int, episode: int, n_slots: int) -> int:
    """Env seed of episode ``episode`` of copy ``slot`` out of ``n_slots``: ``base + slot + episode * n_slots``."""
    n_slots = _check_int("n_slots", n_slots, 1)
    return (
        _check_int("base", base, 0) + _check_int("slot", slot, 0, n_slots) + _check_int("episode", episode, 0) * n_slots
    )


def rllib_n_slots(num_env_runners: int, num_envs_per_env_runner: int) -> int:
    """Sub-envs that sample in an RLlib run: those of the remote env runners, or of the local one if none."""
    runners = max(_check_int("num_env_runners", num_env_runners, 0), 1)
    return runners * _check_int("num_envs_per_env_runner", num_envs_per_env_runner, 1)


def rllib_slot(worker_index: int, env_index: int, num_env_runners: int, num_envs_per_env_runner: int) -> int | None:
    """Copy number of sub-env ``env_index`` of the env runner ``worker_index`` (None: that runner does not sample).

    RLlib numbers the local env runner 0 and the remote ones 1..num_env_runners; the local one
    samples only when there are no remote ones.
    """
    per_runner = _check_int("num_envs_per_env_runner", num_envs_per_env_runner, 1)
    runners = _check_int("num_env_runners", num_env_runners, 0)
    worker = _check_int("worker_index", worker_index, 0, runners + 1)
    env_index = _check_int("env_index", env_index, 0, per_runner)
    if runners == 0:
        return env_index
    if worker == 0:
        return None
    return (worker - 1) * per_runner + env_index


class EpisodeSeeds:
    """The seed stream of one copy: ``next()`` is the seed of its next episode (``episode_seed``)."""

    def __init__(self, base: int, slot: int, n_slots: int):
        episode_seed(base, slot, 0, n_slots)  # validates
        self.base, self.slot, self.n_slots = int(base), int(slot), int(n_slots)
        self.episodes = 0  # episodes started so far

    def next(self) -> int:
        seed = episode_seed(self.base, self.slot, self.episodes, self.n_slots)
        self.episodes += 1
        return seed

    @property
    def last(self) -> int | None:
        """Seed of the latest episode started (None before the first)."""
        return episode_seed(self.base, self.slot, self.episodes - 1, self.n_slots) if self.episodes else None

    def __repr__(self) -> str:
        return f"EpisodeSeeds(base={self.base}, slot={self.slot}, n_slots={self.n_slots}, episodes={self.episodes})"


def segment_base(seed: int, rollouts: list | None = None) -> int:
    """First env seed of a run segment: ``train_seed_base(seed)`` for a new run; for a resumed one (``rollouts``:
    the [first, last] seed ranges of the segments before), the seed after every one of them.

    Episode e of sampling sub-env ``slot`` then starts from ``segment_base + slot + e * n_slots``.
    """
    if rollouts is None:
        return train_seed_base(seed)
    ranges = [r for r in rollouts if r]
    return max([train_seed_base(seed) - 1, *(int(hi) for _, hi in ranges)]) + 1


def first_episode_range(base: int, n_slots: int) -> list[int]:
    """[first, last] seed of the first episode of every one of ``n_slots`` copies: ``[base, base + n_slots - 1]``."""
    return [base, base + _check_int("n_slots", n_slots, 1) - 1]
