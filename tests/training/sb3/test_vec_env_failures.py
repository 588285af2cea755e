"""SB3 adapters with failed bars: a failed slot is done (terminated) when its bar fails, then padded.

The oracle is the plain PettingZoo env stepped with the same seeds and actions: it reports the
bar ``terminated`` in the step it fails in, with that step's observation and reward.
"""

import numpy as np
import pytest

from barswarm_env import barswarm_v0, make_config
from training.sb3.mixed_sizes import MixedSizeVecEnv
from training.sb3.vec_env import BarSwarmVecEnv

N, STEPS, FAIL = 4, 10, 3
FAILING = {"n_bars": N, "max_cycles": STEPS, "failure_step": FAIL, "failure_count": 2}


def _stack(d, agents):
    return np.stack([d[a] for a in agents])


@pytest.mark.parametrize("n_workers", [0, 1])
def test_failed_slot_is_terminated_then_padded(n_workers):
    m_copies, seed = 2, 5
    venv = BarSwarmVecEnv(n_envs=m_copies, seed=seed, n_workers=n_workers, **FAILING)
    refs = [barswarm_v0.parallel_env(**FAILING) for _ in range(m_copies)]
    agents = refs[0].possible_agents
    venv.reset()
    for m, ref in enumerate(refs):
        ref.reset(seed=seed + m)
    rng = np.random.default_rng(0)
    returns = np.zeros(venv.num_envs)
    dead = np.zeros(venv.num_envs, dtype=bool)
    for t in range(1, STEPS + 1):
        actions = rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        for m, ref in enumerate(refs):
            rows = slice(m * N, (m + 1) * N)
            live = [a for a in agents if a in ref.agents]
            acts = {a: actions[m * N + agents.index(a)] for a in live}
            ref_obs, ref_rew, ref_term, ref_trunc, _ = ref.step(acts)
            for k, a in enumerate(agents):
                slot = m * N + k
                info = infos[slot]
                if dead[slot]:  # padded since an earlier step
                    assert rewards[slot] == 0.0 and dones[slot] == (t == STEPS)
                    if t < STEPS:
                        assert not obs[slot].any()
                    else:  # the copy resets: the padding ends as a terminal state of zeros
                        assert not info["terminal_observation"].any()
                        assert "TimeLimit.truncated" not in info and "episode" not in info
                    continue
                returns[slot] += rewards[slot]
                assert rewards[slot] == pytest.approx(ref_rew[a], rel=1e-5, abs=1e-7)
                if ref_term[a]:  # failed in this step: terminated
                    assert t == FAIL and dones[slot]
                    np.testing.assert_array_equal(info["terminal_observation"], ref_obs[a])
                    assert "TimeLimit.truncated" not in info
                    assert info["episode"]["l"] == t
                    assert info["episode"]["r"] == pytest.approx(returns[slot], rel=1e-5)
                    assert not obs[slot].any()  # padding starts at once
                    dead[slot] = True
                elif t == STEPS:
                    assert ref_trunc[a] and dones[slot] and info["TimeLimit.truncated"] is True
                    np.testing.assert_array_equal(info["terminal_observation"], ref_obs[a])
                else:
                    assert not dones[slot]
                    np.testing.assert_array_equal(obs[slot], ref_obs[a])
            assert dead[rows].sum() == (2 if t >= FAIL else 0)
    for m in range(m_copies):  # auto-reset: the copy's next episode, seed + m + M
        fresh, _ = refs[m].reset(seed=seed + m + m_copies)
        np.testing.assert_array_equal(obs[m * N : (m + 1) * N], _stack(fresh, agents))
    venv.close()


def test_copy_whose_bars_all_fail_resets():
    """Every bar fails at step 3: every slot is terminated there and the copy starts its next episode."""
    seed = 11
    venv = BarSwarmVecEnv(n_envs=1, seed=seed, **{**FAILING, "failure_count": N})
    ref = barswarm_v0.parallel_env(**{**FAILING, "failure_count": N})
    venv.reset()
    actions = np.zeros((N, 3), dtype=np.float32)
    for t in range(1, FAIL + 1):
        obs, rewards, dones, infos = venv.step(actions)
        assert dones.all() == (t == FAIL) and dones.any() == (t == FAIL)
    assert all("TimeLimit.truncated" not in i and i["episode"]["l"] == FAIL for i in infos)
    fresh, _ = ref.reset(seed=seed + 1)
    np.testing.assert_array_equal(obs, _stack(fresh, ref.possible_agents))
    obs, _, dones, _ = venv.step(actions)  # no raise: the new episode runs
    assert not dones.any() and venv.seeds_used == (seed, seed + 1)


def test_mixed_sizes_terminate_and_pad_failed_slots():
    vec = MixedSizeVecEnv(make_config(**{k: v for k, v in FAILING.items() if k != "n_bars"}), sizes=[3, 5], seed=0)
    vec.reset()
    actions = np.zeros((vec.num_envs, 3), dtype=np.float32)
    for _ in range(FAIL):
        obs, rewards, dones, infos = vec.step(actions)
    assert dones.sum() == 4  # 2 bars of each size
    for i in np.flatnonzero(dones):
        assert infos[i]["terminal_observation"].shape == (vec.obs_layout.size,)
        assert infos[i]["terminal_observation"].any() and not obs[i].any()
        assert "TimeLimit.truncated" not in infos[i]
    obs, rewards, dones2, _ = vec.step(actions)
    assert not dones2.any() and not obs[dones].any() and not rewards[dones].any()


def test_sb3_trains_through_failures():
    """SB3's NaN check and a short PPO run over episodes in which bars fail (at a rate) and copies reset."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan

    venv = VecCheckNan(
        BarSwarmVecEnv(n_envs=2, seed=0, n_bars=3, max_cycles=12, failure_rate=0.2), raise_exception=True
    )
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=200)
    assert model.num_timesteps >= 200 and len(model.ep_info_buffer) > 0
    venv.close()
