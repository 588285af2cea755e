"""training.core.seeds: one seed per (copy, episode) for SB3's VecEnv and RLlib's env runners (no Ray needed)."""

import itertools

import numpy as np
import pytest

from training.core.seeds import (
    TRAIN_SEED_BLOCK,
    EpisodeSeeds,
    demo_seed_base,
    episode_seed,
    rllib_n_slots,
    rllib_slot,
    train_seed_base,
)

RUNNER_GRID = [(0, 1), (0, 3), (1, 1), (1, 4), (2, 2), (3, 2), (4, 3), (8, 5)]


def rllib_grid_seeds(base, runners, per_runner, episodes):
    """Seed of every (sampling env runner, sub-env, episode), as the env runners draw them."""
    workers = range(1, runners + 1) if runners else [0]
    n_slots = rllib_n_slots(runners, per_runner)
    seeds = {}
    for worker, i in itertools.product(workers, range(per_runner)):
        stream = EpisodeSeeds(base, rllib_slot(worker, i, runners, per_runner), n_slots)
        for e in range(episodes):
            seeds[worker, i, e] = stream.next()
        assert stream.last == seeds[worker, i, episodes - 1]
    return seeds


@pytest.mark.parametrize(("runners", "per_runner"), RUNNER_GRID)
def test_rllib_seeds_of_every_runner_sub_env_and_episode_are_distinct_and_deterministic(runners, per_runner):
    base, episodes = train_seed_base(3), 7
    seeds = rllib_grid_seeds(base, runners, per_runner, episodes)
    assert seeds == rllib_grid_seeds(base, runners, per_runner, episodes)  # deterministic
    values = sorted(seeds.values())
    assert len(set(values)) == len(values) == max(runners, 1) * per_runner * episodes
    # one contiguous range from the base: a run's training seeds are [first, last]
    assert values == list(range(base, base + len(values)))
    # RLlib's own scheme (one reset seed per sub-env: seed + worker_index + i) repeats as soon as there are
    # several runners and several sub-envs per runner; this is what the streams above replace
    workers = range(1, runners + 1) if runners else [0]
    rllib_own = [base + k + i for k in workers for i in range(per_runner)]
    assert (len(set(rllib_own)) < len(rllib_own)) == (runners > 1 and per_runner > 1)


def test_segments_and_runs_of_other_seeds_do_not_meet():
    # a resumed segment starts after the last seed of the one before (training.rllib_train.segment_seed)
    first = rllib_grid_seeds(train_seed_base(0), 2, 2, 5)
    second = rllib_grid_seeds(max(first.values()) + 1, 2, 2, 5)
    assert not set(first.values()) & set(second.values())
    # training seeds of --seed s and s + 1 stay in disjoint blocks, above the demonstrations and held-out seeds
    assert max(first.values()) < demo_seed_base(1) < train_seed_base(1)
    assert train_seed_base(0) == TRAIN_SEED_BLOCK and demo_seed_base(0) == TRAIN_SEED_BLOCK // 2


def test_local_runner_samples_only_without_remote_runners():
    assert rllib_slot(0, 1, 0, 2) == 1
    assert rllib_slot(0, 0, 2, 2) is None
    assert [rllib_slot(k, i, 2, 3) for k in (1, 2) for i in range(3)] == list(range(6))


def test_the_sb3_vec_env_seeds_follow_the_same_scheme():
    # training.train's seeds must not change: BarSwarmVecEnv's copy m, episode e uses seed + m + e * M
    from training.sb3.vec_env import BarSwarmVecEnv

    venv = BarSwarmVecEnv(n_envs=3, seed=500, n_workers=0, n_bars=3)
    try:
        assert venv.seed(500, first_episode=2) == [episode_seed(500, m, 2, 3) for m in range(3)]
        venv.seed(500)
        for episode in range(2):
            venv.reset()
            got = venv.env_method("__getattribute__", "np_random_seed")[::3]  # one entry per slot: 3 bars a copy
            assert got == [episode_seed(500, m, episode, 3) for m in range(3)]
        assert venv.seeds_used == (500, episode_seed(500, 2, 1, 3))
    finally:
        venv.close()


@pytest.mark.parametrize(
    ("call", "error", "message"),
    [
        (lambda: episode_seed(0, 4, 0, 4), ValueError, "slot=4 is invalid: must be in 0..3"),
        (lambda: episode_seed(0, 0, -1, 4), ValueError, "episode=-1 is invalid: must be >= 0"),
        (lambda: episode_seed(0, 0, 0, 0), ValueError, "n_slots=0 is invalid: must be >= 1"),
        (lambda: episode_seed(-5, 0, 0, 1), ValueError, "base=-5 is invalid"),
        (lambda: episode_seed(0, 1.0, 0, 4), TypeError, "slot=1.0 is invalid: expected an integer"),
        (lambda: rllib_slot(3, 0, 2, 2), ValueError, "worker_index=3 is invalid: must be in 0..2"),
        (lambda: rllib_slot(1, 2, 2, 2), ValueError, "env_index=2 is invalid: must be in 0..1"),
        (lambda: rllib_n_slots(1, 0), ValueError, "num_envs_per_env_runner=0 is invalid"),
    ],
)
def test_bad_indices_are_refused_by_name(call, error, message):
    with pytest.raises(error, match=message.replace(".", r"\.")):
        call()


def test_numpy_integers_are_accepted():
    assert episode_seed(np.int64(10), np.int32(1), np.uint8(2), 3) == 10 + 1 + 2 * 3


def test_a_resumed_segment_starts_after_every_seed_recorded_before():
    from training.core.seeds import first_episode_range, segment_base

    base = train_seed_base(2)
    assert segment_base(2) == segment_base(2, []) == base
    assert segment_base(2, [[base, base + 9], None, [base + 10, base + 14]]) == base + 15
    assert first_episode_range(base, 4) == [base, base + 3]
    with pytest.raises(ValueError, match="n_slots=0"):
        first_episode_range(base, 0)
