"""Failed bars (barswarm_env/failures.py): when they fail, that they stop and leave the agent list, the rate.

Oracles: the step count and agent list by hand, the binomial bounds of the failure rate, the
env's own distance matrix for the live diameter, PettingZoo's API, seed and max-cycles tests.
"""

import copy
import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from barswarm_env import barswarm_v0, make_config
from tests.support.pettingzoo_suites import run_pettingzoo_suites


def _step_random(env, rng):
    return env.step({a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents})


def test_failure_step_terminates_the_drawn_bars_then_and_removes_them():
    env = barswarm_v0.parallel_env(n_bars=6, failure_step=4, failure_count=2)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for t in range(1, 8):
        agents = list(env.agents)
        _, rewards, terminations, truncations, _ = _step_random(env, rng)
        assert set(terminations) == set(rewards) == set(truncations) == set(agents)
        dead = [a for a, done in terminations.items() if done]
        assert len(dead) == (2 if t == 4 else 0), t
        if t == 4:
            assert env.agents == [a for a in agents if a not in dead]
            assert list(np.flatnonzero(env.unwrapped.failed)) == [int(a.split("_")[1]) for a in dead]
    assert len(env.agents) == 4
    assert env.unwrapped.swarm_metrics()["failed"] == 2


def test_a_failed_bar_stops_and_stays_in_the_world():
    """bar_0 fails at step 1 while moving; it comes to rest and stays; bar_1 still collides with it."""
    env = barswarm_v0.parallel_env(n_bars=2, failure_step=1).unwrapped
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    env.reset(seed=0, options={"poses": poses})
    # which bar fails is drawn: find it, then drive the other one into it
    _, _, terms, _, _ = env.step({"bar_0": np.array([1.0, 0.0, 0.0]), "bar_1": np.array([1.0, 0.0, 0.0])})
    dead = [int(a.split("_")[1]) for a, done in terms.items() if done][0]
    live = 1 - dead
    rest = env.poses[dead].copy()
    toward = np.sign(poses[dead, 1] - poses[live, 1])  # the live bar's sideways command towards the dead one
    for _ in range(5):
        env.step({f"bar_{live}": np.array([0.0, 0.0, 0.0])})
    np.testing.assert_allclose(env.poses[dead], rest, atol=1e-9)  # at rest, nobody pushing
    for _ in range(40):
        env.step({f"bar_{live}": np.array([0.0, toward, 0.0])})
    assert env.swarm_metrics()["collisions"] >= 1  # the failed bar is still a body the others hit
    assert not np.isnan(env.poses).any()


def test_failure_rate_matches_the_binomial_bounds():
    p, failures, exposures = 0.05, 0, 0
    for seed in range(6):
        env = barswarm_v0.parallel_env(n_bars=20, failure_rate=p, max_cycles=30)
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        while env.agents:
            exposures += len(env.agents)
            _, _, terms, _, _ = _step_random(env, rng)
            failures += sum(terms.values())
    rate = failures / exposures
    assert abs(rate - p) < 4 * np.sqrt(p * (1 - p) / exposures), (rate, exposures)


def test_step_array_keeps_a_row_per_bar_and_ignores_failed_rows():
    env = barswarm_v0.parallel_env(n_bars=5, failure_step=2, failure_count=2).unwrapped
    env.reset(seed=3)
    env.step_array(np.zeros((5, 3)))
    env.step_array(np.zeros((5, 3)))
    failed = env.failed
    assert failed.sum() == 2
    acts = np.full((5, 3), 0.5)
    acts[failed] = np.nan  # a failed bar's row is ignored, whatever it holds
    obs, reward, new_contacts, truncated = env.step_array(acts)
    assert obs.shape[0] == reward.shape[0] == new_contacts.shape[0] == 5
    assert (reward[failed] == 0).all() and not truncated
    acts[~failed] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        env.step_array(acts)


def test_live_diameter_against_the_distance_matrix():
    env = barswarm_v0.parallel_env(n_bars=7, failure_step=1, failure_count=3).unwrapped
    env.reset(seed=4)
    env.step_array(np.zeros((7, 3)))
    live = ~env.failed
    d = env.distance_matrix[np.ix_(live, live)]
    m = env.swarm_metrics()
    assert m["live_diameter"] == pytest.approx(d.max(), rel=1e-12)
    assert m["live_aggregated"] == (d.max() <= env.config.aggregation_diameter)
    assert m["failed"] == 3


def test_failures_are_seeded_and_copies_continue():
    kw = {"n_bars": 8, "failure_rate": 0.05, "failure_step": 5, "failure_count": 2, "actuation_noise": 0.1}

    def run(env, steps, reset_seed=None):
        if reset_seed is not None:
            env.reset(seed=reset_seed)
        rng = np.random.default_rng(7)
        out = []
        for _ in range(steps):
            if not env.agents:
                break
            obs, rewards, terms, _, _ = _step_random(env, rng)
            out.append((sorted(terms.items()), np.stack(list(obs.values())).tolist(), sorted(rewards.items())))
        return out, list(env.agents), env.unwrapped.state().tolist()

    assert run(barswarm_v0.parallel_env(**kw), 30, 2) == run(barswarm_v0.parallel_env(**kw), 30, 2)
    used = barswarm_v0.parallel_env(**kw)
    run(used, 25, 9)
    assert run(used, 30, 2) == run(barswarm_v0.parallel_env(**kw), 30, 2)
    env = barswarm_v0.parallel_env(**kw)
    run(env, 12, 2)
    assert len(env.agents) < 8  # mid-episode with failed bars
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    assert all(c.agents == env.agents for c in clones)
    reference = run(env, 15)
    for clone in clones:
        assert run(clone, 15) == reference


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_pettingzoo_suites_with_failures(embodiment):
    # no rate here: max_cycles_test resets unseeded and needs most agents alive after 4 steps
    kw = {"n_bars": 6, "embodiment": embodiment, "failure_step": 3, "failure_count": 2}
    if embodiment == "unicycle":
        kw["scenario"] = "paper_simulation"
    run_pettingzoo_suites(kw, api_cycles=60, seed_cycles=60)


def test_pettingzoo_api_and_seed_tests_with_a_failure_rate():
    kw = {"n_bars": 6, "failure_rate": 0.05, "actuation_noise": 0.1, "sensing_position_noise": 0.01}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # infinite Box bounds are by design
        parallel_api_test(barswarm_v0.parallel_env(**kw), num_cycles=100)
        parallel_seed_test(lambda: barswarm_v0.parallel_env(**kw), num_cycles=100)
        api_test(barswarm_v0.env(**kw, failure_step=3, failure_count=2), num_cycles=80)  # the AEC form


def test_every_bar_failing_ends_the_episode():
    env = barswarm_v0.parallel_env(n_bars=3, failure_step=2, failure_count=3)
    env.reset(seed=0)
    env.step({a: np.zeros(3) for a in env.agents})
    _, _, terms, truncs, _ = env.step({a: np.zeros(3) for a in env.agents})
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    with pytest.raises(ValueError, match="no live agents"):
        env.step({})


def test_failure_fields_are_validated():
    with pytest.raises(ValueError, match="failure_step=600 is invalid with max_cycles=500"):
        make_config(failure_step=600)
    with pytest.raises(ValueError, match="failure_count=11 is invalid with n_bars=10"):
        make_config(failure_count=11, failure_step=5)
    with pytest.raises(ValueError, match="failure_rate"):
        make_config(failure_rate=1.5)
    with pytest.raises(ValueError, match="failure_count"):
        make_config(failure_count=0)
    with pytest.raises(TypeError, match="failure_step"):
        make_config(failure_step=2.5)


def test_actions_for_failed_bars_are_ignored_unknown_names_still_refused():
    """TorchRL's wrapper sends an action for every agent of its group: a failed bar's is ignored."""
    env = barswarm_v0.parallel_env(n_bars=4, failure_step=1, failure_count=2)
    env.reset(seed=0)
    env.step({a: np.zeros(3) for a in env.agents})
    _, rewards, _, _, _ = env.step({a: np.full(3, np.nan) if a not in env.agents else np.zeros(3)
                                    for a in env.possible_agents})  # fmt: skip
    assert set(rewards) == set(env.agents)
    with pytest.raises(ValueError, match="unknown or finished agent"):
        env.step({**{a: np.zeros(3) for a in env.agents}, "bar_9": np.zeros(3)})


def test_fields_that_would_do_nothing_are_refused():
    with pytest.raises(ValueError, match="failure_count=2 is invalid with failure_step=0"):
        make_config(failure_count=2)
    with pytest.raises(ValueError, match="observation_delay_random=True is invalid with observation_delay=0"):
        make_config(observation_delay_random=True)
