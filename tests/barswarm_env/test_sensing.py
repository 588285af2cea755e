"""Imperfect sensing (barswarm_env/sensing.py) against hand-computed cases, shapely and the perfect env.

Noise statistics are checked over many draws (mean and std within 4 standard errors), the
distances against shapely and a hand-computed parallel-bar case, the drop rate against its
binomial bounds, the delays exactly against the perfect env's observations.
"""

import copy

import numpy as np
import pytest
import shapely

from barswarm_env import NEIGHBOR, barswarm_v0, make_config
from barswarm_env.scenarios.orchard.disc_distance import segment_disc_distance
from barswarm_env.scenarios.orchard.scenario import TRUNK
from barswarm_env.sensing import OWN_LINEAR, OWN_OMEGA, SensingModel

N = 10
DRAWS = 400  # repeats of one observation: N * K * DRAWS samples per statistic


def _perfect(**kwargs):
    env = barswarm_v0.parallel_env(n_bars=N, **kwargs).unwrapped
    obs, _ = env.reset(seed=3)
    return env, np.stack([obs[a] for a in env.possible_agents])


def _model(env, **fields):
    cfg = env.config.replace(**fields)
    return SensingModel(cfg, env.obs_layout, env._scenario)


def _draws(model, obs, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([model.measure(obs, rng) for _ in range(DRAWS)])


def _check_normal(samples, sigma):
    samples = np.asarray(samples, dtype=float).ravel()
    n = len(samples)
    assert abs(samples.mean()) < 4 * sigma / np.sqrt(n), (samples.mean(), sigma, n)
    assert abs(samples.std() - sigma) < 4 * sigma / np.sqrt(2 * n), (samples.std(), sigma, n)


def test_position_noise_statistics():
    env, obs = _perfect()
    sigma = 0.05
    out = _draws(_model(env, sensing_position_noise=sigma), obs)
    layout = env.obs_layout
    nb, nb0 = layout.neighbor_block(out), layout.neighbor_block(obs)
    assert (nb0[..., NEIGHBOR.present] == 1).all()  # complete graph, K = N - 1: every slot holds a neighbour
    _check_normal(nb[..., NEIGHBOR.rel_position] - nb0[..., NEIGHBOR.rel_position], sigma)
    # nothing else of the slot changes but the distance
    for field in (NEIGHBOR.rel_orientation, NEIGHBOR.half_length, NEIGHBOR.present):
        np.testing.assert_allclose(nb[..., field], np.broadcast_to(nb0[..., field], nb[..., field].shape), atol=1e-6)
    own = slice(0, layout.own_size)
    np.testing.assert_array_equal(out[..., own], np.broadcast_to(obs[:, own], out[..., own].shape))


def test_orientation_noise_statistics():
    env, obs = _perfect()
    sigma = 0.1
    out = _draws(_model(env, sensing_orientation_noise=sigma), obs)
    layout = env.obs_layout
    angle = lambda o: np.arctan2(*np.moveaxis(layout.neighbor_block(o)[..., NEIGHBOR.rel_orientation], -1, 0))  # noqa: E731
    error = np.angle(np.exp(1j * (angle(out) - angle(obs))))  # wrapped to (-pi, pi]
    _check_normal(error, sigma)
    np.testing.assert_allclose(
        np.hypot(*np.moveaxis(layout.neighbor_block(out)[..., NEIGHBOR.rel_orientation], -1, 0)), 1.0, atol=1e-6
    )


def test_noisy_distance_is_the_segment_distance_of_the_noisy_pose():
    """Shapely oracle: each slot's distance is that of bar i (origin, along x) to the noisy neighbour."""
    env, obs = _perfect()
    out = _model(env, sensing_position_noise=0.1, sensing_orientation_noise=0.3).measure(obs, np.random.default_rng(1))
    layout = env.obs_layout
    nb = layout.neighbor_block(out).astype(float)
    h_i = out[:, layout.own_half_length][:, 0].astype(float)
    for i in range(N):
        own = shapely.LineString([(-h_i[i], 0.0), (h_i[i], 0.0)])
        for slot in nb[i]:
            rel, h_j = slot[NEIGHBOR.rel_position], slot[NEIGHBOR.half_length][0]
            u = slot[NEIGHBOR.rel_orientation][::-1]  # (sin, cos) -> (cos, sin)
            other = shapely.LineString([rel - h_j * u, rel + h_j * u])
            assert slot[NEIGHBOR.distance][0] == pytest.approx(own.distance(other), abs=2e-6)


def test_noisy_distance_of_parallel_bars_hand_computed():
    """Two parallel bars along x, h = 0.3325: d = |y| where their projections overlap, else the end gap."""
    h = 0.3325
    env = barswarm_v0.parallel_env(n_bars=2).unwrapped
    obs, _ = env.reset(options={"poses": np.array([[0.0, 0.0, 0.0], [0.3, 0.2, 0.0]])})
    obs = np.stack([obs[a] for a in env.possible_agents])
    out = _draws(_model(env, sensing_position_noise=0.4), obs)
    nb = env.obs_layout.neighbor_block(out)[..., 0, :].astype(float)  # (DRAWS, 2, slot)
    x, y = np.abs(nb[..., NEIGHBOR.rel_position.start]), np.abs(nb[..., NEIGHBOR.rel_position.start + 1])
    expected = np.where(x <= 2 * h, y, np.hypot(x - 2 * h, y))
    np.testing.assert_allclose(nb[..., NEIGHBOR.distance.start], expected, atol=2e-6)
    assert (x > 2 * h).any() and (x <= 2 * h).any()  # both cases occur


def test_own_velocity_noise_statistics():
    env, obs = _perfect()
    out = _draws(_model(env, sensing_velocity_noise=0.02, sensing_turn_rate_noise=0.2), obs)
    vel, vel0 = out[..., env.obs_layout.own_velocity], obs[:, env.obs_layout.own_velocity]
    _check_normal(vel[..., OWN_LINEAR] - vel0[:, OWN_LINEAR], 0.02)
    _check_normal(vel[..., OWN_OMEGA] - vel0[:, OWN_OMEGA], 0.2)
    nb = env.obs_layout.neighbors
    np.testing.assert_array_equal(out[..., nb], np.broadcast_to(obs[:, nb], out[..., nb].shape))


def test_drop_rate_and_dropped_slots_look_empty():
    env, obs = _perfect()
    p = 0.3
    out = _draws(_model(env, sensing_drop_probability=p), obs)
    nb, nb0 = env.obs_layout.neighbor_block(out), env.obs_layout.neighbor_block(obs)
    present = nb[..., NEIGHBOR.present][..., 0] == 1
    dropped = ~present
    n = dropped.size
    assert abs(dropped.mean() - p) < 4 * np.sqrt(p * (1 - p) / n)
    assert (nb[dropped] == 0).all()  # all zeros, like an empty slot
    kept = np.broadcast_to(nb0, nb.shape)[present]
    np.testing.assert_array_equal(nb[present], kept)  # the others untouched


def test_sensing_range_keeps_exactly_the_neighbours_within_it():
    env, obs = _perfect()
    reach = 1.5
    out = _model(env, sensing_range=reach).measure(obs, np.random.default_rng(0))
    nb, nb0 = env.obs_layout.neighbor_block(out), env.obs_layout.neighbor_block(obs)
    within = nb0[..., NEIGHBOR.distance][..., 0] <= reach
    assert within.any() and (~within).any()
    np.testing.assert_array_equal(nb[within], nb0[within])
    assert (nb[~within] == 0).all()


def test_trunk_noise_keeps_the_trunk_distance_consistent():
    env, obs = _perfect(scenario="orchard_aggregate", trunk_sensing_radius=3.0)
    sigma = 0.05
    trunks = env.scenario_slices["trunks"]
    out = _draws(_model(env, sensing_position_noise=sigma), obs)
    block = out[..., trunks].reshape(DRAWS, N, -1, TRUNK.size).astype(float)
    block0 = obs[:, trunks].reshape(N, -1, TRUNK.size).astype(float)
    present = block0[..., TRUNK.present][..., 0] == 1
    assert present.any()
    error = (block[..., TRUNK.rel_position] - block0[..., TRUNK.rel_position])[:, present]
    _check_normal(error, sigma)
    h = out[..., env.obs_layout.own_half_length].astype(float)  # (DRAWS, N, 1)
    own = np.zeros(block.shape[:3] + (3,))
    expected = segment_disc_distance(own, h, block[..., TRUNK.rel_position], env.config.trunk_radius)
    np.testing.assert_allclose(block[..., TRUNK.distance][..., 0][:, present], expected[:, present], atol=2e-6)
    assert (block[:, ~present] == 0).all()  # empty trunk slots stay empty


def _rollout(env, steps, seed=0, action_seed=5):
    acts = np.random.default_rng(action_seed).uniform(-1, 1, (steps, env.config.n_bars, 3))
    obs, _ = env.reset(seed=seed)
    seen = [np.stack([obs[a] for a in env.possible_agents])]
    for a in acts:
        seen.append(env.step_array(a)[0].copy())
    return np.array(seen)


@pytest.mark.parametrize("k", [1, 3])
def test_observation_delay_is_exact(k):
    perfect = _rollout(barswarm_v0.parallel_env(n_bars=N).unwrapped, 12)
    late = _rollout(barswarm_v0.parallel_env(n_bars=N, observation_delay=k).unwrapped, 12)
    for t in range(len(late)):
        np.testing.assert_array_equal(late[t], perfect[max(t - k, 0)])


def test_random_delay_draws_every_lag_from_zero_to_k():
    k, steps = 3, 60
    perfect = _rollout(barswarm_v0.parallel_env(n_bars=N).unwrapped, steps)
    env = barswarm_v0.parallel_env(n_bars=N, observation_delay=k, observation_delay_random=True).unwrapped
    late = _rollout(env, steps)
    lags = []
    for t in range(k, len(late)):  # from step k on every lag 0..k is a distinct past step
        for i in range(N):
            match = [lag for lag in range(k + 1) if np.array_equal(late[t, i], perfect[t - lag, i])]
            assert match, f"bar {i} at step {t} sees no observation of the last {k} steps"
            lags.append(match[0])
    counts = np.bincount(lags, minlength=k + 1)
    p, n = 1 / (k + 1), len(lags)
    assert (np.abs(counts / n - p) < 4 * np.sqrt(p * (1 - p) / n)).all(), counts


def test_noise_is_delayed_with_its_measurement():
    """Noise belongs to the measurement: with a delay, step t shows step t - k's noisy measurement."""
    k, steps = 2, 8
    kw = dict(n_bars=N, sensing_position_noise=0.01)
    noisy = _rollout(barswarm_v0.parallel_env(**kw).unwrapped, steps)
    late = _rollout(barswarm_v0.parallel_env(**kw, observation_delay=k).unwrapped, steps)
    for t in range(len(late)):
        np.testing.assert_array_equal(late[t], noisy[max(t - k, 0)])


def test_models_off_draw_nothing_and_models_on_draw_fixed_shapes():
    """Perfect: the generator does not move during an episode. Drops only: K uniforms per bar and step."""
    env = barswarm_v0.parallel_env(n_bars=N).unwrapped
    _rollout(env, 5)
    after_spawn = barswarm_v0.parallel_env(n_bars=N).unwrapped
    after_spawn.reset(seed=0)
    assert env.np_random.bit_generator.state == after_spawn.np_random.bit_generator.state
    dropping = barswarm_v0.parallel_env(n_bars=N, sensing_drop_probability=0.5).unwrapped
    _rollout(dropping, 5)
    rng = copy.deepcopy(after_spawn.np_random)
    for _ in range(6):  # the reset's observation, then 5 steps
        rng.random((N, N - 1))
    assert dropping.np_random.bit_generator.state == rng.bit_generator.state


def test_sensing_fields_are_validated():
    for name, bad in [
        ("sensing_position_noise", -0.1),
        ("sensing_orientation_noise", float("nan")),
        ("sensing_drop_probability", 1.5),
        ("sensing_range", -1.0),
        ("observation_delay", -1),
        ("observation_delay", 1001),
    ]:
        with pytest.raises(ValueError, match=name):
            make_config(**{name: bad})
    with pytest.raises(TypeError, match="observation_delay"):
        make_config(observation_delay=1.5)
    with pytest.raises(TypeError, match="observation_delay_random"):
        make_config(observation_delay_random=1)
