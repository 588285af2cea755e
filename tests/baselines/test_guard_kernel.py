"""The orchard expert's compiled guards (``baselines.guard_kernel``) give the numpy guards' results."""

from __future__ import annotations

import numpy as np
import pytest

from barswarm_env import kernels
from baselines.swarm_law import neighbourhood
from tests.data import record_expert_actions as record

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


@pytest.mark.parametrize("name", ["orchard_transit_n10_bar", "orchard_transit_n10_unicycle"])
def test_compiled_guards_are_the_numpy_ones(name, monkeypatch):
    """Recorded transit observations, random commands and common drifts (so that both guards bind often)."""
    monkeypatch.setenv("BARSWARM_BACKEND", "numba")
    env, policy = record.make_case(name)
    rng = np.random.default_rng(0)
    bound = trunk_bound = 0
    for obs in np.load(record.OUT)[f"{name}/obs"]:
        obs = np.asarray(obs, dtype=float)
        _, d, rate = policy.law_terms(obs)
        h = obs[:, policy.layout.own_half_length]
        centres, radius, present = policy.trunk_view(obs)
        _, g, trunk_rate = policy.trunk_terms(h, centres, radius, present)
        own, common = policy.goal_split(neighbourhood(obs, policy.layout), policy.goal_offset(obs))
        common = common + np.column_stack((rng.normal(0.0, 0.2, (len(obs), 2)), np.zeros(len(obs))))
        velocity = common + rng.normal(0.0, 0.3, (len(obs), 3))
        fast_command = rng.normal(0.0, 5.0, (len(obs), 3))  # towards trunks fast enough for their guard to bind
        results = []
        for compiled in (True, False):
            policy.compiled = compiled
            guarded = policy.neighbour_guard(velocity, common, d, rate)
            results.append((guarded, policy.trunk_guard(fast_command, g, trunk_rate)))
        policy.compiled = True
        (fast, fast_trunk), (slow, slow_trunk) = results
        np.testing.assert_allclose(fast, slow, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(fast_trunk, slow_trunk, rtol=1e-13, atol=0)  # einsum sums in its own order
        bound += int(np.sum(~np.isclose(slow, velocity).all(axis=1)))
        trunk_bound += int(np.sum(slow_trunk < 1.0))
    assert bound > 20 and trunk_bound > 0  # the guards did scale commands down
    env.close()
