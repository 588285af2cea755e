"""The orchard expert's compiled trunk terms (``orchard_kernel.trunk_terms``) are the numpy ones."""

from __future__ import annotations

import numpy as np
import pytest

from barswarm_env import kernels
from tests.data import record_expert_actions as record

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


@pytest.mark.parametrize("name", ["orchard_aggregate_n10_proximity", "orchard_transit_n10_bar"])
def test_compiled_trunk_terms_are_the_numpy_ones(name, monkeypatch):
    """On recorded observations, with trunks out of the slots, far, near and (moved onto the bar) touching it."""
    monkeypatch.setenv("BARSWARM_BACKEND", "numba")
    env, policy = record.make_case(name)
    seen = near = 0
    for obs in np.load(record.OUT)[f"{name}/obs"]:
        obs = np.asarray(obs, dtype=float)
        h = obs[:, policy.layout.own_half_length]
        centres, radius, present = policy.trunk_view(obs)
        centres[0, 0] = (0.1, 0.0)  # a trunk centre on bar 0's centreline: the distance's gradient is 0 there
        fast = policy.trunk_terms(h, centres, radius, present)
        policy.compiled = False
        slow = policy.trunk_terms(h, centres, radius, present)
        policy.compiled = True
        np.testing.assert_allclose(fast[0], slow[0], rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(fast[1], slow[1])
        np.testing.assert_array_equal(fast[2], slow[2])
        seen += int(present.sum())
        near += int(np.sum(fast[1] < policy.reach))
    assert seen > 0 and near > 0  # present trunks, some within the barrier's reach
    env.close()
