"""The reference policies of baselines/simple.py: random and idle, against per-agent references.

Oracle for ``RandomPolicy``: one ``rng.uniform(low, high)`` per agent from a generator of the same seed
(what the policy drew before it drew all agents at once): the same numbers, bit for bit.
"""

import numpy as np

from barswarm_env import barswarm_v0
from baselines.simple import IdlePolicy, RandomPolicy


def test_random_policy_draws_what_one_draw_per_agent_gives():
    env = barswarm_v0.parallel_env(n_bars=7, max_cycles=30)
    obs, _ = env.reset(seed=3)
    policy, reference = RandomPolicy(env, seed=11), np.random.default_rng(11)
    while env.agents:
        actions = policy(obs)
        assert list(actions) == env.agents
        for a, act in actions.items():
            space = env.action_space(a)
            expected = reference.uniform(space.low, space.high).astype(np.float32)
            assert act.dtype == np.float32 and act.shape == space.shape
            assert act.tobytes() == expected.tobytes()
            assert space.contains(act)
        obs, *_ = env.step(actions)
    assert policy({}) == {}


def test_idle_policy_is_zero_for_every_agent():
    env = barswarm_v0.parallel_env(n_bars=5, embodiment="unicycle")
    obs, _ = env.reset(seed=0)
    actions = IdlePolicy(env)(obs)
    assert list(actions) == env.agents and IdlePolicy(env)({}) == {}
    for a, act in actions.items():
        assert act.dtype == np.float32 and act.shape == env.action_space(a).shape and not act.any()
