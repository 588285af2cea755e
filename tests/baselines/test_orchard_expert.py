"""The orchard expert: its trunk barrier and goal gradients (finite differences), its decoding, a short episode."""

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from baselines.orchard_expert import OrchardExpertPolicy
from baselines.policies import make_policy
from baselines.swarm_law import SwarmLawPolicy


def policy_and_obs(scenario, seed=0, steps=40, **kwargs):
    env = barswarm_v0.parallel_env(scenario=scenario, **kwargs)
    obs, _ = env.reset(seed=seed)
    policy = make_policy("expert", env)
    for _ in range(steps):  # until trunks are in sight
        obs, *_ = env.step(policy(obs))
    return env, policy, np.stack([obs[a] for a in env.unwrapped.possible_agents]).astype(float)


def test_expert_is_the_orchard_expert_on_orchards_only():
    assert isinstance(make_policy("expert", barswarm_v0.parallel_env(scenario="orchard_transit")), OrchardExpertPolicy)
    plain = make_policy("expert", barswarm_v0.parallel_env(scenario="paper_simulation"))
    assert type(plain) is SwarmLawPolicy
    with pytest.raises(ValueError, match="needs an orchard scenario"):
        OrchardExpertPolicy(barswarm_v0.parallel_env(scenario="paper_simulation"))


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_trunk_barrier_velocity_is_minus_the_gradient_by_finite_differences(embodiment):
    env, policy, obs = policy_and_obs("orchard_aggregate", embodiment=embodiment)
    h = np.full(len(obs), 0.3325)
    centres, radius, present = policy.trunk_view(obs)
    assert present.any()
    velocity, g, _ = policy.trunk_terms(h[:, None], centres, radius, present)
    eps = 1e-6
    for c in range(3):
        step = np.zeros((len(obs), 1, 3))
        step[..., c] = eps
        up = policy.extra_potential(step, h, centres, radius, present, None)[:, 0]
        down = policy.extra_potential(-step, h, centres, radius, present, None)[:, 0]
        np.testing.assert_allclose(-velocity[:, c], (up - down) / (2 * eps), rtol=1e-5, atol=1e-7)
    # the clearances the guard uses are the observed distances less the contact radius
    block = obs[:, policy.trunk_slice].reshape(len(obs), -1, 5)
    np.testing.assert_allclose(g[present], block[..., 3][present] - env.unwrapped.config.contact_radius, atol=1e-6)


def test_goal_term_gradient_by_finite_differences():
    _, policy, obs = policy_and_obs("orchard_transit", steps=5)
    goal = policy.goal_offset(obs)
    rel = np.random.default_rng(0).normal(size=(len(obs), 1, 2))
    _, grad = policy.goal_terms(rel, goal)
    eps = 1e-6
    for c in range(2):
        step = np.zeros(2)
        step[c] = eps
        fd = (policy.goal_terms(rel + step, goal)[0] - policy.goal_terms(rel - step, goal)[0]) / (2 * eps)
        np.testing.assert_allclose(grad[..., c], fd, rtol=1e-6, atol=1e-9)


def test_a_short_aggregate_episode_touches_nothing_and_lowers_j():
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", max_cycles=300)
    obs, _ = env.reset(seed=9000)
    j0 = env.unwrapped.swarm_metrics()["lyapunov"]
    policy = make_policy("expert", env)
    while env.agents:
        obs, *_ = env.step(policy(obs))
    m = env.unwrapped.swarm_metrics()
    assert m["collisions"] == 0 and m["static_collisions"] == 0
    assert m["lyapunov"] < 0.5 * j0
