"""Episodes with every imperfection on: a seed fixes them, resets are clean, copies continue, PettingZoo agrees."""

import copy
import pickle

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from tests.support.pettingzoo_suites import run_pettingzoo_suites

SENSING = {
    "sensing_position_noise": 0.01,
    "sensing_orientation_noise": 0.05,
    "sensing_velocity_noise": 0.01,
    "sensing_turn_rate_noise": 0.1,
    "sensing_drop_probability": 0.2,
    "sensing_range": 1.5,
    "observation_delay": 3,
    "observation_delay_random": True,
}
ACTUATION = {"command_delay": 2, "actuation_gain_noise": 0.1, "actuation_noise": 0.05}
SETTINGS = {
    "bar": {"n_bars": 6, **SENSING, **ACTUATION},
    "unicycle": {"n_bars": 4, "embodiment": "unicycle", "scenario": "paper_simulation", **SENSING, **ACTUATION,
                 "wheel_slip": 0.3},  # fmt: skip
    "orchard": {"n_bars": 4, "scenario": "orchard_aggregate", **SENSING, **ACTUATION},
}
STEPS = 25


def _run(env, seed, steps=STEPS, reset=True):
    """(observations, rewards, final state) of ``steps`` steps of fixed random actions, after a reset if asked."""
    size = env.action_space("bar_0").shape[0]
    acts = np.random.default_rng(4).uniform(-1, 1, (steps, env.config.n_bars, size))
    seen, rewards = [], []
    if reset:
        obs, _ = env.reset(seed=seed)
        seen.append(np.stack([obs[a] for a in env.possible_agents]))
    for a in acts:
        obs, reward, _, _ = env.step_array(a)
        seen.append(obs.copy())
        rewards.append(reward)
    return np.array(seen), np.array(rewards), env.state()


@pytest.mark.parametrize("name", SETTINGS)
def test_seed_fixes_the_episode_and_resets_are_clean(name):
    kw = SETTINGS[name]
    first = _run(barswarm_v0.parallel_env(**kw).unwrapped, seed=11)
    again = _run(barswarm_v0.parallel_env(**kw).unwrapped, seed=11)
    used = barswarm_v0.parallel_env(**kw).unwrapped
    _run(used, seed=5, steps=40)  # an earlier episode fills the delay lines and moves the generator
    after = _run(used, seed=11)
    for a, b, c in zip(first, again, after):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    other = _run(barswarm_v0.parallel_env(**kw).unwrapped, seed=12)
    assert not np.array_equal(first[0], other[0])


@pytest.mark.parametrize("name", SETTINGS)
def test_pickle_and_deepcopy_continue_bit_for_bit(name):
    env = barswarm_v0.parallel_env(**SETTINGS[name]).unwrapped
    _run(env, seed=3, steps=10)  # mid-episode: the delay lines are full and the generator has moved
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    assert all(c.np_random.bit_generator.state == env.np_random.bit_generator.state for c in clones)
    reference = _run(env, seed=None, reset=False)
    for clone in clones:
        for a, b in zip(_run(clone, seed=None, reset=False), reference):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["bar", "unicycle"])
def test_pettingzoo_suites_with_imperfections(name):
    run_pettingzoo_suites(SETTINGS[name], api_cycles=40, seed_cycles=40)
