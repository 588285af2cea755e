"""Tests for ``step_array``, the dict-free form of ``step`` used by the batched training adapters.

Oracle: ``step`` itself. The same seed and actions must give bit-identical
observations, rewards, contact counts and truncation through either form, for
both embodiments, and an episode that mixes the forms must still pickle and
replay bit for bit.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from barswarm_env import barswarm_v0

CASES = [
    pytest.param({"n_bars": 4, "max_cycles": 30}, id="bar"),
    pytest.param({"n_bars": 3, "max_cycles": 30, "embodiment": "unicycle"}, id="unicycle"),
    pytest.param({"n_bars": 6, "max_cycles": 30, "topology": "proximity", "reward": "global"}, id="proximity"),
    # two parallel bars, bar_0 driven sideways into bar_1: contacts and collision penalties occur
    pytest.param({"n_bars": 2, "max_cycles": 30, "collision_penalty": 0.5}, id="contact"),
]
SIDE_BY_SIDE = np.array([[0.0, 0.0, 0.0], [0.0, 0.3, 0.0]])


def random_actions(env, steps, seed=0):
    space = env.action_space(env.possible_agents[0])
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.2, 1.2, (steps, len(env.possible_agents), space.shape[0])).astype(np.float32)


@pytest.mark.parametrize("kwargs", CASES)
def test_step_array_matches_step(kwargs):
    by_dict, by_array = barswarm_v0.parallel_env(**kwargs), barswarm_v0.parallel_env(**kwargs).unwrapped
    actions = random_actions(by_dict, kwargs["max_cycles"])
    options = None
    if kwargs.get("collision_penalty"):
        options = {"poses": SIDE_BY_SIDE}
        actions[:] = (0.0, 1.0, 0.0)  # bar_0 sideways towards bar_1, bar_1 pushed back
        actions[:, 1] = (0.0, -1.0, 0.0)
    by_dict.reset(seed=5, options=options)
    by_array.reset(seed=5, options=options)
    contacts = 0
    for t, act in enumerate(actions):
        agents = by_dict.agents
        obs, rew, term, trunc, info = by_dict.step(dict(zip(agents, act)))
        obs_a, rew_a, new_contacts, truncated = by_array.step_array(act)
        assert obs_a.dtype == np.float32 and rew_a.shape == new_contacts.shape == (len(agents),)
        np.testing.assert_array_equal(obs_a, np.stack([obs[a] for a in agents]))
        np.testing.assert_array_equal(rew_a, [rew[a] for a in agents])
        assert new_contacts.tolist() == [info[a]["new_contacts"] for a in agents]
        assert truncated == all(trunc.values()) == (t == kwargs["max_cycles"] - 1)
        assert not any(term.values())
        contacts += int(new_contacts.sum())
    assert by_array.agents == by_dict.agents == []
    if kwargs.get("collision_penalty"):
        assert contacts > 0, "the crowded case must exercise the contact path"


def test_mixed_forms_pickle_and_replay():
    env = barswarm_v0.parallel_env(n_bars=4, max_cycles=40).unwrapped
    actions = random_actions(env, 20, seed=1)
    env.reset(seed=2)
    for k, act in enumerate(actions):
        if k % 2:
            env.step(dict(zip(env.agents, act)))
        else:
            env.step_array(act)
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.state(), env.state())
    nxt = random_actions(env, 1, seed=9)[0]
    np.testing.assert_array_equal(clone.step_array(nxt)[0], env.step_array(nxt)[0])


def test_step_array_keeps_its_own_copy_of_the_actions():
    env = barswarm_v0.parallel_env(n_bars=3, max_cycles=10).unwrapped
    env.reset(seed=0)
    act = np.full((3, 3), 0.5)  # float64: np.asarray would alias it
    env.step_array(act)
    act[:] = -1.0  # the caller reuses its buffer
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.state(), env.state())


def test_step_array_new_contacts_of_a_step_without_contacts_are_the_callers():
    """On a step without a new contact the new-contact array is a new writable array of zeros (the env keeps one
    array of zeros for such steps): a caller that writes into every array it gets sees the same later arrays, and
    the same rewards and dict infos, as a twin env whose caller writes nothing."""
    kwargs = {"n_bars": 2, "max_cycles": 30, "collision_penalty": 0.5}
    twins = [barswarm_v0.parallel_env(**kwargs).unwrapped for _ in range(2)]
    for env in twins:
        env.reset(seed=0, options={"poses": np.array([[0.0, 0.0, 0.0], [0.0, 0.3, 0.0]])})
    push = np.array([[0.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # bar_1 driven into bar_0, then held: both kinds of step
    seen, kinds = [], set()
    for k in range(20):
        if k % 2:  # the dict step too: its infos read the same contact arrays
            out = [env.step({"bar_0": push[0], "bar_1": push[1]}) for env in twins]
            assert out[0][4] == out[1][4] and out[0][1] == out[1][1]
            continue
        (_, reward, new, _), (_, want_reward, want, _) = (env.step_array(push) for env in twins)
        assert new.dtype == np.int64 and new.flags.writeable and new.shape == (2,)
        assert not any(np.shares_memory(new, old) for old in seen)
        np.testing.assert_array_equal(new, want)
        np.testing.assert_array_equal(reward, want_reward)
        kinds.add(bool(want.any()))
        new[:] = 7  # the caller writes into its array
        seen.append(new)
    assert kinds == {True, False}  # the run had steps with a new contact and steps without


def test_step_array_rejects_bad_input_and_loses_nothing():
    env = barswarm_v0.parallel_env(n_bars=3, max_cycles=2).unwrapped
    env.reset(seed=0)
    before = env.state()
    with pytest.raises(ValueError, match=r"shape \(3, 2\).*must be \(3, 3\)"):
        env.step_array(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"shape \(9,\)"):
        env.step_array(np.zeros(9))
    with pytest.raises(TypeError, match=r"dict to step\(\)"):
        env.step_array({a: np.zeros(3) for a in env.agents})
    with pytest.raises(TypeError, match=r"numeric array of shape \(3, 3\)"):
        env.step_array([["a", "b", "c"]] * 3)
    bad = np.zeros((3, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"bar_1.*not finite"):
        env.step_array(bad)
    np.testing.assert_array_equal(env.state(), before)  # nothing above advanced the episode
    clone = pickle.loads(pickle.dumps(env))  # nor entered its replay record
    np.testing.assert_array_equal(clone.state(), before)
    env.step_array(np.zeros((3, 3)))
    assert env.step_array(np.zeros((3, 3)))[3] is True
    with pytest.raises(ValueError, match=r"reset"):
        env.step_array(np.zeros((3, 3)))
