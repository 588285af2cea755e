"""The SB3 and RLlib routes run an episode in which bars fail (the TorchRL route: benchmarl/test_torchrl.py).

SB3 (``BarSwarmVecEnv``, ``MixedSizeVecEnv``) keeps one slot per bar: a failed bar's slot is done
(terminated) in its failure step, then padded (zeros, reward 0) until its copy resets
(tests/training/sb3/test_vec_env_failures.py). RLlib's PettingZoo wrapper drops a failed agent from its
dicts after the step it terminated in.
"""

import numpy as np
import pytest

from barswarm_env import make_config
from training.sb3.mixed_sizes import MixedSizeVecEnv
from training.sb3.vec_env import BarSwarmVecEnv

FAILING = {"failure_step": 3, "failure_count": 2, "max_cycles": 10}


def test_sb3_vec_env_runs_an_episode_with_failed_bars():
    vec = BarSwarmVecEnv(n_envs=2, seed=0, n_bars=4, **FAILING)
    vec.reset()
    rewards, dones = [], []
    for _ in range(10):
        _, r, d, _ = vec.step(np.full((8, 3), 0.3, dtype=np.float32))
        rewards.append(r)
        dones.append(d)
    rewards, dones = np.array(rewards), np.array(dones)
    failed = dones[2]  # the failure step: the failed slots are done (terminated) there
    assert failed.sum() == 4 and not dones[:2].any() and not dones[3:9].any() and dones[9].all()
    dead = rewards[3:9] == 0  # failed slots earn 0 after their failure step; live ones move and earn
    assert dead[:, failed].all() and not dead[:, ~failed].all()


def test_mixed_size_vec_env_runs_an_episode_with_failed_bars():
    vec = MixedSizeVecEnv(make_config(**FAILING), sizes=[3, 5], n_envs=1, seed=0)
    vec.reset()
    for _ in range(10):
        _, _, dones, _ = vec.step(np.zeros((vec.num_envs, 3), dtype=np.float32))
    assert dones.all()


def test_rllib_wrapper_drops_failed_agents():
    pytest.importorskip("ray")
    from training.rllib.env import make_env

    env = make_env({"n_bars": 4, **FAILING})
    obs, _ = env.reset(seed=0)
    seen = []
    for _ in range(10):
        obs, _, terminated, truncated, _ = env.step({a: np.zeros(3, np.float32) for a in obs})
        seen.append((sorted(obs), sum(v for k, v in terminated.items() if k != "__all__")))
    assert [n for _, n in seen[:3]] == [0, 0, 2]
    assert all(len(agents) == 2 for agents, _ in seen[3:])
    assert truncated["__all__"]
