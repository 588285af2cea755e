"""The expert law: state form against a slow shapely/finite-difference oracle, and the observation form."""

import numpy as np
import pytest
import shapely

from barswarm_env import barswarm_v0
from barswarm_env.actions import world_to_body
from barswarm_env.geometry import bar_distance_grad
from baselines.swarm_law import (
    ExpertSettings,
    SwarmLawPolicy,
    guard_scale,
    local_law,
    neighbourhood,
    saturation_scale,
    step_scale,
    swarm_law,
)
from tests.support.shapely_oracle import bar_segment

FD_EPS = 1e-6


def _shapely_distance(pi, pj, hi, hj):
    return shapely.distance(bar_segment(pi, hi), bar_segment(pj, hj))


def slow_law(poses, h, adjacency, a, b, k_c, consensus):
    """Plain loop over pairs: shapely distance, central finite differences for the gradient."""
    n = len(poses)
    out = np.zeros((n, 3))
    for i in range(n):
        for j in range(n):
            if i == j or not adjacency[i, j]:
                continue
            d = _shapely_distance(poses[i], poses[j], h[i], h[j])
            grad = np.zeros(3)
            for k in range(3):
                e = np.zeros(3)
                e[k] = FD_EPS
                grad[k] = (
                    _shapely_distance(poses[i] + e, poses[j], h[i], h[j])
                    - _shapely_distance(poses[i] - e, poses[j], h[i], h[j])
                ) / (2 * FD_EPS)
            out[i] -= grad * (a * d - b / d**2)
            dth = poses[j, 2] - poses[i, 2]
            if consensus == "paper":
                out[i, 2] += k_c * np.sin(dth)
            elif consensus == "nematic":
                out[i, 2] += k_c * 0.5 * np.sin(2 * dth)
    return out


def _random_state(rng, n, spread=3.0, gap=0.05):
    h = rng.uniform(0.1, 0.5, n)
    while True:
        poses = np.column_stack((rng.uniform(-spread, spread, (n, 2)), rng.uniform(-np.pi / 2, np.pi / 2, n)))
        i, j = np.triu_indices(n, 1)
        d, _, _ = bar_distance_grad(poses[i], poses[j], h[i], h[j])
        if d.min() > gap:
            return poses, h


def _random_graph(rng, n):
    upper = np.triu(rng.random((n, n)) < 0.6, 1)
    return (upper | upper.T).astype(int)


@pytest.mark.parametrize("consensus", ["paper", "nematic", "none"])
def test_state_form_matches_slow_oracle(consensus):
    rng = np.random.default_rng(7)
    for _ in range(8):
        n = int(rng.integers(2, 7))
        poses, h = _random_state(rng, n)
        adj = _random_graph(rng, n)
        a, b, k_c = rng.uniform(0.5, 2), rng.uniform(0.01, 0.1), rng.uniform(0.1, 2)
        fast = swarm_law(poses, h, adj, a, b, k_c, consensus)
        slow = slow_law(poses, h, adj, a, b, k_c, consensus)
        np.testing.assert_allclose(fast, slow, rtol=1e-5, atol=1e-5)


def test_state_form_scalar_half_length_and_descent():
    rng = np.random.default_rng(3)
    poses, _ = _random_state(rng, 6)
    adj = np.ones((6, 6), int) - np.eye(6, dtype=int)
    v = swarm_law(poses, 0.3, adj, 1.0, 0.02, 1.0)
    np.testing.assert_allclose(v, swarm_law(poses, np.full(6, 0.3), adj, 1.0, 0.02, 1.0))
    # Theorem 1 in continuous time: J decreases along the law (small Euler step).
    env = barswarm_v0.parallel_env(n_bars=6, half_length=0.3)

    def lyap(p):
        env.reset(options={"poses": p})
        return env.unwrapped.swarm_metrics()["lyapunov"]

    assert lyap(poses + 1e-4 * v) < lyap(poses)


def _expert_env(**kwargs):
    env = barswarm_v0.parallel_env(**kwargs)
    obs, _ = env.reset(seed=11)
    for _ in range(5):  # leave the spawn so that own velocities are non-zero
        obs, *_ = env.step({a: env.action_space(a).sample() * 0.2 for a in env.agents})
    return env, obs


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"n_bars": 6, "topology": "ring", "consensus": "nematic"},
        {"n_bars": 5, "half_length": [0.2, 0.3, 0.25, 0.4, 0.35], "topology": "random", "consensus": "none"},
    ],
)
def test_observation_form_equals_state_form(kwargs):
    """Bare policy (saturation only) from observations = saturated state-form law in body frame."""
    env, obs = _expert_env(**kwargs)
    base = env.unwrapped
    cfg = base.config
    policy = SwarmLawPolicy(env, ExpertSettings(clearance_guard=False, step_candidates=()))
    actions = policy(obs)
    v = swarm_law(
        base.poses, cfg.half_lengths, base.adjacency, cfg.attraction, cfg.repulsion, cfg.consensus_gain, cfg.consensus
    )
    v = v * saturation_scale(v, cfg.max_speed, cfg.max_turn_rate)[:, None]
    expected = world_to_body(v, base.body_angles, cfg)
    got = np.stack([actions[a] for a in env.agents])
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-5)


def test_saturation_scales_whole_command():
    v = np.array([[1.0, 0.0, 0.1], [0.1, 0.1, 3.0], [0.1, 0.0, 0.1]])
    s = saturation_scale(v, 0.5, 1.5)
    np.testing.assert_allclose(s, [0.5, 0.5, 1.0])
    scaled = v * s[:, None]
    assert np.all(np.linalg.norm(scaled[:, :2], axis=1) <= 0.5 + 1e-12)
    assert np.all(np.abs(scaled[:, 2]) <= 1.5 + 1e-12)


def test_guard_and_step_control_only_shrink_the_command():
    env, obs = _expert_env()
    policy = SwarmLawPolicy(env)
    stacked = np.stack([obs[a] for a in env.agents])
    nbh = neighbourhood(stacked, env.unwrapped.obs_layout)
    cfg = env.unwrapped.config
    velocity, d, rate = local_law(nbh, cfg)
    velocity = velocity * saturation_scale(velocity, cfg.max_speed, cfg.max_turn_rate)[:, None]
    tau = step_scale(nbh, cfg, velocity, cfg.dt, policy.settings.step_candidates)
    g = guard_scale(velocity, d, rate, cfg.bar_radius, cfg.dt, policy.settings.guard_fraction)
    assert np.all((tau >= 0) & (tau <= 1)) and np.all((g > 0) & (g <= 1))
    full = policy.body_velocity(stacked)
    # Same direction as the law, never longer.
    cos = np.einsum("nc,nc->n", full, velocity) / (np.linalg.norm(full, axis=1) * np.linalg.norm(velocity, axis=1))
    moving = np.linalg.norm(full, axis=1) > 1e-12
    np.testing.assert_allclose(cos[moving], 1.0, atol=1e-9)


def test_guard_limits_closing_speed_toward_a_near_neighbour():
    # Two parallel bars 0.1 m apart; a command straight at the neighbour.
    env = barswarm_v0.parallel_env(n_bars=2)
    obs, _ = env.reset(options={"poses": [[0, 0, 0], [0, 0.1, 0]]})
    nbh = neighbourhood(np.stack([obs["bar_0"]]), env.unwrapped.obs_layout)
    cfg = env.unwrapped.config
    _, d, rate = local_law(nbh, cfg)
    v = np.array([[0.0, cfg.max_speed, 0.0]])
    g = guard_scale(v, d, rate, cfg.bar_radius, cfg.dt, 0.5)
    closing = g[0] * cfg.max_speed * cfg.dt
    assert closing == pytest.approx(0.5 * 0.5 * (0.1 - 2 * cfg.bar_radius))


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
@pytest.mark.parametrize("name", ["expert", "expert_bare", "printed_law", "point_mass", "random", "idle"])
def test_every_baseline_acts_inside_the_action_space(name, embodiment):
    from baselines.policies import make_policy

    env = barswarm_v0.parallel_env(n_bars=5, embodiment=embodiment, max_cycles=20)
    policy = make_policy(name, env, seed=0)
    obs, _ = env.reset(seed=2)
    while env.agents:
        actions = policy(obs)
        assert set(actions) == set(env.agents)
        assert all(env.action_space(a).contains(act) for a, act in actions.items())
        obs, *_ = env.step(actions)
