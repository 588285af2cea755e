"""The expert under imperfect sensing: never NaN, and the robust option (``ExpertSettings.robust``).

- An observed distance of 0 (a noisy pose touching or overlapping its neighbour) gives a finite
  action that backs away from the neighbour, on the compiled and the numpy path.
- The episode in which the plain expert returned NaN (seed 1000, ``sensing_position_noise=0.03``)
  runs to its end with finite actions.
- At zero noise the robust option changes no action; with it on, an episode where the plain expert
  touches has no contact.
"""

from __future__ import annotations

import numpy as np
import pytest

from barswarm_env import barswarm_v0, kernels
from barswarm_env.observations import NEIGHBOR
from baselines.evaluation.episode import run_episode
from baselines.swarm_law import ExpertSettings, SwarmLawPolicy

BACKENDS = [
    "numpy",
    pytest.param("numba", marks=pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")),
]


def _env(**kw):
    return barswarm_v0.parallel_env(n_bars=10, scenario="paper_simulation", **kw)


def _policy(env, backend, monkeypatch, settings=ExpertSettings()):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    policy = SwarmLawPolicy(env, settings)
    assert policy.compiled == (backend == "numba")
    return policy


def _overlapping_observation(env, rel):
    """Bar 0's observation with one neighbour at relative position ``rel``, parallel, at distance 0."""
    base = env.unwrapped
    obs, _ = env.reset(seed=0)
    row = np.array(obs["bar_0"], dtype=np.float32)
    layout = base.obs_layout
    block = layout.neighbor_block(row[None])[0].copy()
    block[:] = 0.0
    block[0, NEIGHBOR.rel_position] = rel
    block[0, NEIGHBOR.rel_orientation] = (0.0, 1.0)  # sin, cos: parallel
    block[0, NEIGHBOR.distance] = 0.0
    block[0, NEIGHBOR.half_length] = row[layout.own_half_length][0]
    block[0, NEIGHBOR.present] = 1.0
    row[layout.neighbors] = block.reshape(-1)
    return row


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rel", [(0.0, 0.01), (0.3, -0.01), (0.0, 0.0)])
def test_observed_distance_zero_gives_a_finite_push_apart(rel, backend, monkeypatch):
    env = _env()
    policy = _policy(env, backend, monkeypatch)
    row = _overlapping_observation(env, rel)
    velocity = policy.body_velocity(row[None])[0]
    assert np.all(np.isfinite(velocity))
    # hand-computed direction: away from the neighbour's midpoint, perpendicular to the bars
    # (the own bar's +y when the neighbour's midpoint is at or below y = 0, -y when above)
    away = -np.sign(rel[1]) if rel[1] != 0 else 1.0
    assert velocity[1] * away > 0.1 * env.unwrapped.config.max_speed
    action = policy({"bar_0": row})["bar_0"]
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_nan_episode_runs_to_its_end(backend, monkeypatch):
    """Seed 1000 at 0.03 m: a noisy pose overlapped its neighbour at step 168 (bar_1) and the expert returned NaN."""
    env = _env(sensing_position_noise=0.03)
    policy = _policy(env, backend, monkeypatch)
    obs, _ = env.reset(seed=1000)
    steps = 0
    while env.agents:
        actions = policy(obs)
        assert all(np.all(np.isfinite(a)) for a in actions.values()), f"non-finite action at step {steps}"
        obs, *_ = env.step(actions)
        steps += 1
    assert steps == env.unwrapped.config.max_cycles


@pytest.mark.parametrize("backend", BACKENDS)
def test_robust_option_changes_nothing_at_zero_noise(backend, monkeypatch):
    env = _env()
    plain = _policy(env, backend, monkeypatch)
    robust = _policy(env, backend, monkeypatch, ExpertSettings(robust=True))
    assert robust.guard_margin == 0.0 and robust.guard_horizon == plain.guard_horizon
    obs, _ = env.reset(seed=9001)
    for _ in range(60):
        a, b = plain(obs), robust(obs)
        for name in a:
            np.testing.assert_array_equal(a[name], b[name])
        obs, *_ = env.step(a)


def test_robust_option_keeps_clear_where_the_plain_expert_touches():
    """0.03 m of position noise, seed 9001 (tuning range), 200 steps: the plain expert touches, the robust one not."""
    env = _env(sensing_position_noise=0.03, max_cycles=200)
    plain = run_episode(env, SwarmLawPolicy(env), seed=9001).summary
    robust = run_episode(env, SwarmLawPolicy(env, ExpertSettings(robust=True)), seed=9001).summary
    assert plain["collisions"] > 0
    assert robust["collisions"] == 0
    assert robust["j_reduction"] > 0.9  # it still aggregates


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
def test_robust_compiled_and_numpy_paths_agree(monkeypatch):
    """Noise and delay on (a margin, a longer horizon): the compiled loop gives the numpy reference's velocities."""
    env = _env(sensing_position_noise=0.03, observation_delay=1)
    compiled = _policy(env, "numba", monkeypatch, ExpertSettings(robust=True))
    reference = _policy(env, "numpy", monkeypatch, ExpertSettings(robust=True))
    assert compiled.guard_margin == pytest.approx(4 * 0.03) and compiled.guard_horizon == pytest.approx(0.05 + 3 * 0.05)
    obs, _ = env.reset(seed=9002)
    for _ in range(40):
        rows = np.stack([obs[a] for a in env.agents])
        np.testing.assert_allclose(compiled.body_velocity(rows), reference.body_velocity_numpy(rows), rtol=0, atol=1e-9)
        obs, *_ = env.step(compiled(obs))
