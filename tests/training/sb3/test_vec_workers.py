"""BarSwarmVecEnv with worker processes: the same results as in one process, and clean failure.

Oracle: the in-process adapter (``n_workers=0``), itself checked against the
parallel env in ``test_training.py``; every array and info must be identical.
"""

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")

from training.sb3.copy_group import ASLEEP, split_copies  # noqa: E402
from training.sb3.vec_env import BarSwarmVecEnv  # noqa: E402

SMALL = {"n_bars": 3, "max_cycles": 5}


def rollout(venv, steps, seed=0):
    rng = np.random.default_rng(seed)
    out = [venv.reset()]
    for _ in range(steps):
        obs, rewards, dones, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32))
        out.append((obs, rewards, dones, infos))
    return out


def assert_same(a, b):
    np.testing.assert_array_equal(a[0], b[0])
    for (obs_a, rew_a, done_a, info_a), (obs_b, rew_b, done_b, info_b) in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(rew_a, rew_b)
        np.testing.assert_array_equal(done_a, done_b)
        assert [set(i) for i in info_a] == [set(i) for i in info_b]
        for ia, ib in zip(info_a, info_b):
            assert ia["new_contacts"] == ib["new_contacts"]
            if "episode" in ia:
                assert ia["episode"]["r"] == ib["episode"]["r"] and ia["episode"]["l"] == ib["episode"]["l"]
                np.testing.assert_array_equal(ia["terminal_observation"], ib["terminal_observation"])


@pytest.mark.parametrize(
    "n_workers, start_method",
    [(1, None), (2, None), (1, "spawn")],  # spawn: the only start method on Windows, macOS's default
)
def test_workers_give_the_in_process_results(n_workers, start_method):
    steps = 2 * SMALL["max_cycles"] + 2  # two auto-resets per copy
    reference = BarSwarmVecEnv(n_envs=4, seed=11, **SMALL)
    venv = BarSwarmVecEnv(n_envs=4, seed=11, n_workers=n_workers, start_method=start_method, **SMALL)
    try:
        assert_same(rollout(venv, steps), rollout(reference, steps))
        assert venv.seeds_used == reference.seeds_used
        venv.seed(3)  # the seed stream restarts in the workers too
        reference.seed(3)
        assert_same(rollout(venv, 3, seed=1), rollout(reference, 3, seed=1))
    finally:
        venv.close()


def test_worker_copies_answer_the_attribute_api():
    venv = BarSwarmVecEnv(n_envs=2, seed=0, n_workers=1, render_mode="rgb_array", render_size=64, **SMALL)
    try:
        venv.reset()
        assert venv.get_attr("render_mode") == ["rgb_array"] * 6
        venv.set_attr("tag", "x", indices=[4])  # slot 4: copy 1, in the worker
        assert venv.get_attr("tag", indices=[3]) == ["x"]
        assert not hasattr(venv.envs[0], "tag") and len(venv.envs) == 1
        metrics = venv.env_method("swarm_metrics", indices=[0, 3])
        reference = BarSwarmVecEnv(n_envs=2, seed=0, **SMALL)
        reference.reset()
        np.testing.assert_equal(metrics, reference.env_method("swarm_metrics", indices=[0, 3]))  # NaN == NaN
        with pytest.raises(RuntimeError, match=r"worker process of copies \[1\].*AttributeError"):
            venv.env_method("no_such_method", indices=[3])
        require("pygame")
        assert venv.render().shape == (128, 64, 3)  # one tile per copy, the worker's included
    finally:
        venv.close()


def test_reset_options_reach_the_copy_in_the_worker():
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 4.0, 0.5]])
    venv = BarSwarmVecEnv(n_envs=2, seed=0, n_workers=1, **SMALL)
    try:
        venv.set_options([{}] * 3 + [{"poses": poses}] * 3)  # copy 1's slots
        venv.reset()
        np.testing.assert_allclose(venv.get_attr("poses", indices=[3])[0], poses)
        assert not np.allclose(venv.get_attr("poses", indices=[0])[0], poses)
    finally:
        venv.close()


def test_non_finite_action_is_rejected_before_any_copy_moves():
    venv = BarSwarmVecEnv(n_envs=2, seed=0, n_workers=1, **SMALL)
    reference = BarSwarmVecEnv(n_envs=2, seed=0, **SMALL)
    try:
        venv.reset(), reference.reset()
        bad = np.zeros((6, 3), dtype=np.float32)
        bad[4, 1] = np.nan
        with pytest.raises(ValueError, match=r"slot 4 \(copy 1, bar_1\) is not finite"):
            venv.step(bad)
        good = np.full((6, 3), 0.3, dtype=np.float32)
        np.testing.assert_array_equal(venv.step(good)[0], reference.step(good)[0])
    finally:
        venv.close()


@pytest.mark.parametrize("asleep", [False, True], ids=["spinning", "asleep"])
def test_dead_worker_is_reported_not_waited_for(asleep):
    """Whether the worker died spinning (the step is only posted in shared memory) or asleep on its pipe (the
    step also sends a wake-up down the closed pipe), the step says that it died. The signal's ASLEEP slot is
    set by hand after the kill, so that the path taken does not depend on how long the kill took."""
    venv = BarSwarmVecEnv(n_envs=2, seed=0, n_workers=1, **SMALL)
    try:
        venv.reset()
        remote = venv._remotes[0]
        remote.process.kill()
        remote.process.join()
        remote._signal.values[ASLEEP] = int(asleep)
        with pytest.raises(RuntimeError, match=r"died"):
            venv.step(np.zeros((6, 3), dtype=np.float32))
    finally:
        venv.close()


def test_close_stops_the_workers():
    venv = BarSwarmVecEnv(n_envs=3, seed=0, n_workers=2, **SMALL)
    processes = [remote.process for remote in venv._remotes]
    venv.reset()
    venv.close()
    assert all(not p.is_alive() for p in processes)
    venv.close()  # twice is harmless


@pytest.mark.parametrize("bad", [-1, 2, 1.0, True])
def test_bad_worker_count_is_refused(bad):
    with pytest.raises(ValueError, match=r"n_workers=.* must be an int from 0 to n_envs - 1 = 1"):
        BarSwarmVecEnv(n_envs=2, n_workers=bad, **SMALL)


def test_split_copies_covers_every_copy_once():
    for n_copies in range(1, 12):
        for n_workers in range(n_copies):
            parts = split_copies(n_copies, n_workers)
            assert len(parts) == n_workers + 1 and all(parts)
            assert [m for part in parts for m in part] == list(range(n_copies))
    assert split_copies(8, 1) == [[0, 1, 2], [3, 4, 5, 6, 7]]  # the training process takes a smaller share


def test_a_worker_whose_training_process_closed_the_pipe_stops_quietly():
    """On Ctrl-C the training process may close its end before reading a reply (BrokenPipeError once)."""
    import multiprocessing

    from training.sb3.copy_group import _reply

    parent, child = multiprocessing.Pipe()
    assert _reply(child, ("ok", 1)) and parent.recv() == ("ok", 1)
    parent.close()
    assert _reply(child, ("ok", 2)) is False  # no exception, no traceback
    child.close()
