"""``ShieldedEnv`` for training: the physics runs the filter's action; the penalty, the reset infos and the counts.

Oracles: ``SafetyFilter.filter_agents`` called directly on the observations the env last returned,
and a plain env stepped with its output; the penalty recomputed by hand from the infos; PettingZoo's
parallel API test.
"""

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from baselines.policies import make_policy
from baselines.safety import SafetyFilter, ShieldedEnv, ShieldSettings

KW = {"scenario": "paper_simulation", "n_bars": 5, "max_cycles": 12, "spawn_size": 1.5}


def test_the_physics_runs_the_filters_action_and_the_reward_pays_the_penalty():
    w, settings = 0.8, ShieldSettings(margin=0.01)
    env = ShieldedEnv(barswarm_v0.parallel_env(**KW), settings, penalty=w)
    plain = barswarm_v0.parallel_env(**KW)
    filt = SafetyFilter(plain, settings)
    obs, infos = env.reset(seed=3)
    ref_obs, _ = plain.reset(seed=3)
    assert all(i["shield_change"] == 0.0 and i["shield_intervened"] is False for i in infos.values())
    policy = make_policy("charge", plain, 0)
    counts, steps = np.zeros(3), 0
    while env.agents:
        proposed = policy(obs)
        obs, rewards, _, _, infos = env.step(proposed)
        executed, step = filt.filter_agents(ref_obs, proposed)
        ref_obs, ref_rewards, _, _, _ = plain.step(executed)
        for k, a in enumerate(plain.possible_agents):
            np.testing.assert_array_equal(obs[a], ref_obs[a])
            assert infos[a]["shield_change"] == step.change[k]
            assert rewards[a] == pytest.approx(ref_rewards[a] - w * infos[a]["shield_change"], abs=1e-12)
        counts += (len(proposed), step.intervened.sum(), step.change.sum())
        steps += 1
    assert steps == KW["max_cycles"] and counts[1] > 0  # charge made the filter act
    np.testing.assert_allclose(env.episode_counts, counts)
    env.reset(seed=4)
    assert not env.episode_counts.any()


def test_penalty_zero_keeps_the_inner_rewards_and_the_api_holds():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(ShieldedEnv(barswarm_v0.parallel_env(**KW), penalty=0.5), num_cycles=12)
    env = ShieldedEnv(barswarm_v0.parallel_env(**KW))
    plain = barswarm_v0.parallel_env(**KW)
    filt = SafetyFilter(plain)
    obs, _ = env.reset(seed=5)
    ref_obs, _ = plain.reset(seed=5)
    policy = make_policy("charge", plain, 0)
    for _ in range(4):
        proposed = policy(obs)
        obs, rewards, _, _, _ = env.step(proposed)
        ref_obs, ref_rewards, _, _, _ = plain.step(filt.filter_agents(ref_obs, proposed)[0])
        assert rewards == ref_rewards


@pytest.mark.parametrize("penalty", [-0.1, float("nan"), True, "1"])
def test_a_bad_penalty_is_refused(penalty):
    with pytest.raises(ValueError, match=r"penalty=.* is invalid: must be a finite number >= 0"):
        ShieldedEnv(barswarm_v0.parallel_env(**KW), penalty=penalty)
