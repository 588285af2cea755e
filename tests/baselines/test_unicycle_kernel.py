"""The compiled unicycle conversion (``baselines.unicycle_kernel``) gives the numpy reference's robot actions."""

from __future__ import annotations

import numpy as np
import pytest

from barswarm_env import barswarm_v0, kernels
from baselines.swarm_law import ExpertSettings, SwarmLawPolicy
from baselines.unicycle import unicycle_actions, unicycle_actions_numpy

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


@pytest.mark.parametrize("speed_share", [0.7, float("inf")])
def test_compiled_conversion_is_the_numpy_one(speed_share, monkeypatch):
    """On an episode's observations, with bar velocities from rest to far beyond the robots' limits (the cap,
    the common scaling and a zero turn rate, numpy's sinc at 0, all taken), both give the same actions."""
    monkeypatch.setenv("BARSWARM_BACKEND", "numba")
    env = barswarm_v0.parallel_env(n_bars=8, embodiment="unicycle", spawn_size=3.0)
    cfg, layout = env.unwrapped.config, env.unwrapped.obs_layout
    expert = SwarmLawPolicy(env)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    saturated = 0
    for step in range(15):
        o = np.array([obs[a] for a in env.agents])
        v = rng.normal(0.0, [0.0, 0.05, 0.5, 3.0][step % 4], (len(o), 3))
        v[0] = 0.0  # at rest: zero turn rates
        s = ExpertSettings()
        args = (v, o, layout, cfg, s.endpoint_feedforward, s.endpoint_gain, speed_share)
        got, want = unicycle_actions(*args), unicycle_actions_numpy(*args)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
        saturated += int(np.sum(np.isclose(np.abs(want).max(axis=1), 1.0)))
        obs, *_ = env.step(expert(obs))
    assert saturated > 5  # the common scaling to the limits was exercised
    env.close()
