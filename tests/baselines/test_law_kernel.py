"""The vectorised pieces of the compiled expert (``baselines.law_kernel``) equal the scalar kernels bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from barswarm_env import kernels
from baselines import law_kernel

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


def _slots(rng, k):
    """k neighbour bars around the own one: random, crossing, parallel, colinear, touching and identical ones."""
    rel = rng.normal(0.0, 1.0, (k, 2))
    theta = rng.uniform(-np.pi, np.pi, k)
    h = rng.uniform(0.1, 1.0, k)
    rel[:4] = ((0.0, 0.0), (0.3, 0.0), (0.0, 0.5), (2.0, 0.0))  # crossing/identical, colinear, parallel, end to end
    theta[:4] = (np.pi / 2, 0.0, 0.0, 0.0)
    h[:4] = (0.5, 0.5, 0.5, 1.0)
    return rel, np.cos(theta), np.sin(theta), h


def _ends(rel, ux, uy, hj):
    """The slots' first ends, their direction vectors 2 h u and squared lengths, as ``_closest_many`` takes them."""
    djx, djy = 2.0 * hj * ux, 2.0 * hj * uy
    return rel[:, 0] - hj * ux, rel[:, 1] - hj * uy, djx, djy, djx * djx + djy * djy


@pytest.mark.parametrize("seed", range(5))
def test_closest_many_is_the_scalar_closest(seed):
    rng = np.random.default_rng(seed)
    k = 37
    rel, ux, uy, hj = _slots(rng, k)
    ax, ay, djx, djy, l_jj = _ends(rel, ux, uy, hj)
    for px, py, rot, h in [(0.0, 0.0, 0.0, 1.0), (*rng.normal(0, 0.1, 2), rng.normal(0, 0.3), 0.5)]:
        cx, cy = math.cos(rot), math.sin(rot)
        d, t, wx, wy = (np.full(k, np.nan) for _ in range(4))
        law_kernel._closest_many(px, py, cx, cy, h, ax, ay, djx, djy, l_jj, k, d, t, wx, wy)
        want = np.array([kernels.closest(px, py, cx, cy, h, *rel[j], ux[j], uy[j], hj[j]) for j in range(k)])
        np.testing.assert_array_equal(np.stack((d, t), axis=1), want[:, [kernels.CLOSEST_D, kernels.CLOSEST_T]])
        np.testing.assert_array_equal(np.stack((wx, wy), axis=1), want[:, kernels.CLOSEST_W])
        assert np.any(d == 0.0) and np.any(d > 0.0)  # both branches (crossing and not) are covered


@pytest.mark.parametrize("floor", [0.0, 0.05])
@pytest.mark.parametrize("mode", sorted(kernels.CONSENSUS_CODES.values()))
def test_slot_potentials_are_the_scalar_potential(floor, mode):
    rng = np.random.default_rng(1)
    k = 41
    d = np.concatenate(([0.0, 0.01, 0.02, np.inf], rng.uniform(0.0, 3.0, k - 4)))
    dth = rng.uniform(-np.pi, np.pi, k)
    present = rng.random(k) < 0.8
    present[3] = False  # an empty slot's d is inf
    law = np.array([0.4, 0.01, 0.02, floor, 0.3, mode, 1.0, 1.0])
    phi, terms = np.empty(k), np.full(k, np.nan)
    rot = 0.2
    law_kernel._slot_potentials(d, dth, rot, present, k, law, phi, terms)
    want = [
        law_kernel._potential(d[j], dth[j] - rot, *law[:5], mode) if present[j] else 0.0 for j in range(k)
    ]
    np.testing.assert_array_equal(terms, want)


@pytest.mark.parametrize("name", ["bar_n10_proximity_centreline", "orchard_aggregate_n10_proximity", "bar_n10_nematic"])
def test_law_terms_are_local_law(name, monkeypatch):
    """The law-only mode (what the orchard expert uses) gives ``swarm_law.local_law``'s velocity, distances
    and, in present slots, rates, on recorded observations with empty slots among them."""
    from baselines.swarm_law import local_law, neighbourhood
    from tests.data import record_expert_actions as record

    monkeypatch.setenv("BARSWARM_BACKEND", "numba")
    env, policy = record.make_case(name)
    empty = 0
    for obs in np.load(record.OUT)[f"{name}/obs"]:
        nbh = neighbourhood(obs, policy.layout)
        want = local_law(nbh, policy.config, policy.settings)
        got = policy.law_terms(obs)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_array_equal(got[2][nbh.present], want[2][nbh.present])
        assert np.all(got[2][~nbh.present] == 0.0)
        empty += int(np.sum(~nbh.present))
    assert empty > 0 or "proximity" not in name  # the proximity cases have empty slots
    env.close()


@pytest.mark.parametrize("seed", range(3))
def test_closest_many_sqrt_mode_is_the_scalar_closest_to_rounding(seed):
    """``exact=False`` takes the distances as sqrt(wx^2 + wy^2): within two ulps of ``kernels.closest``'s hypot."""
    rng = np.random.default_rng(seed)
    k = 37
    rel, ux, uy, hj = _slots(rng, k)
    ax, ay, djx, djy, l_jj = _ends(rel, ux, uy, hj)
    px, py, rot, h = (*rng.normal(0, 0.1, 2), rng.normal(0, 0.3), 0.5)
    cx, cy = math.cos(rot), math.sin(rot)
    d, t, wx, wy = (np.full(k, np.nan) for _ in range(4))
    law_kernel._closest_many(px, py, cx, cy, h, ax, ay, djx, djy, l_jj, k, d, t, wx, wy, False)
    want = np.array([kernels.closest(px, py, cx, cy, h, *rel[j], ux[j], uy[j], hj[j]) for j in range(k)])
    np.testing.assert_array_equal(t, want[:, kernels.CLOSEST_T])
    np.testing.assert_allclose(d, want[:, kernels.CLOSEST_D], rtol=4.5e-16, atol=0)
    assert np.any(d == 0.0) and np.any(d > 0.0)


@pytest.mark.parametrize("mode", sorted(kernels.CONSENSUS_CODES.values()))
def test_direct_consensus_terms_are_the_angle_ones_to_rounding(mode):
    """``_torque_direct`` and ``_slot_potentials_direct`` (from the slots' unit directions and the rotation's
    cos and sin) against ``_torque`` and ``_slot_potentials`` (library sin/cos of atan2 angles), aligned,
    anti-aligned and random orientations, with and without a barrier floor."""
    rng = np.random.default_rng(2)
    k = 64
    dth = np.concatenate(([0.0, 1e-9, -1e-6, np.pi, -np.pi + 1e-7, np.pi / 2], rng.uniform(-np.pi, np.pi, k - 6)))
    cu, su = np.cos(dth), np.sin(dth)
    dth = np.arctan2(su, cu)
    d = np.concatenate(([0.01, 0.03, 0.05], rng.uniform(0.0, 3.0, k - 3)))
    present = rng.random(k) < 0.9
    for floor in (0.0, 0.05):
        law = np.array([0.4, 0.01, 0.02, floor, 0.3, mode, 1.0, 1.0])
        for rot in (0.0, 0.2, -1e-8):
            phi, want, got = np.empty(k), np.empty(k), np.empty(k)
            law_kernel._slot_potentials(d, dth, rot, present, k, law, phi, want)
            law_kernel._slot_potentials_direct(d, cu, su, math.cos(rot), math.sin(rot), present, k, law, got)
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15)
            assert np.all(got[~present] == 0.0)
    torque = [law_kernel._torque_direct(cu[j], su[j], 0.3, mode) for j in range(k)]
    np.testing.assert_allclose(torque, [law_kernel._torque(x, 0.3, mode) for x in dth], rtol=0, atol=1e-15)
