"""The compiled backend computes what the numpy reference computes (and the reference what shapely says)."""

import numpy as np
import pytest
import shapely

from barswarm_env import barswarm_v0, graph, kernels, make_config
from barswarm_env.geometry import bar_distance
from barswarm_env.observations import ObservationLayout
from barswarm_env.snapshot import NumbaBackend, NumpyBackend

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed (extra 'fast')")


def _state(rng, n, spread):
    st = np.zeros((n, 6))
    st[:, :2] = rng.uniform(-spread, spread, (n, 2))
    st[:, 2] = rng.uniform(-10, 10, n)  # unwrapped physical angles
    st[:, 3:] = rng.normal(0, 0.3, (n, 3))
    return st


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_bars": 10},
        {"n_bars": 25, "topology": "proximity", "interaction_radius": 0.8, "observed_neighbors": 4},
        {"n_bars": 6, "topology": "ring", "consensus": "nematic", "half_length": [0.1, 0.2, 0.3, 0.4, 0.2, 0.3]},
        {"n_bars": 12, "topology": "random", "consensus": "none", "observed_neighbors": 3},
    ],
)
def test_backends_agree(kwargs):
    cfg = make_config(**kwargs)
    layout = ObservationLayout(cfg.n_slots)
    fast, ref = NumbaBackend(cfg, layout), NumpyBackend(cfg, layout)
    rng = np.random.default_rng(0)
    static = graph.static_edges(cfg, rng)
    for _ in range(5):
        st = _state(rng, cfg.n_bars, 2.0)
        a, b = fast.snapshot(st, static), ref.snapshot(st, static)
        np.testing.assert_array_equal(a.edges, b.edges)
        np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.edge_d, b.edge_d, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.shares, b.shares, rtol=1e-10)
        assert a.lyapunov == pytest.approx(b.lyapunov, rel=1e-12)
        np.testing.assert_allclose(a.obs, b.obs, rtol=1e-6, atol=1e-6)
        act = rng.uniform(-2, 2, (cfg.n_bars, 3))
        wa, wb = np.zeros((2 * cfg.n_bars, 3)), np.zeros((2 * cfg.n_bars, 3))
        assert fast.commands(act, st, wa) and ref.commands(act, st, wb)
        np.testing.assert_allclose(wa, wb, rtol=1e-12, atol=1e-12)
        act[3, 1] = np.nan
        assert not fast.commands(act, st, wa) and not ref.commands(act, st, wb)


def test_scalar_distance_matches_shapely():
    rng = np.random.default_rng(5)
    n = 3000
    p = rng.uniform(-1, 1, (n, 2, 2))
    th = rng.uniform(-np.pi, np.pi, (n, 2))
    h = rng.uniform(0.05, 0.8, (n, 2))
    u = np.stack((np.cos(th), np.sin(th)), -1)
    ends = np.stack((p - h[..., None] * u, p + h[..., None] * u), axis=2)
    expected = shapely.distance(shapely.linestrings(ends[:, 0]), shapely.linestrings(ends[:, 1]))
    got = np.array([kernels.closest(*p[k, 0], *u[k, 0], h[k, 0], *p[k, 1], *u[k, 1], h[k, 1])[0] for k in range(n)])
    np.testing.assert_allclose(got, expected, atol=1e-12)


@pytest.mark.parametrize("spread", [0.5, 3.0, 20.0])
def test_grid_candidates_equal_brute_force(spread):
    rng = np.random.default_rng(int(spread * 10))
    pos = rng.uniform(-spread, spread, (300, 2))
    h = rng.uniform(0.1, 0.4, 300)
    ci, cj = kernels.grid_candidates(pos, h, 0.7)
    np.testing.assert_array_equal(np.stack((ci, cj), 1), graph.proximity_candidates(pos, h, 0.7))


def test_proximity_edges_are_exact():
    env = barswarm_v0.parallel_env(n_bars=40, topology="proximity", interaction_radius=0.6, spawn_size=5.0)
    env.reset(seed=3)
    poses = env.unwrapped.poses
    h = env.unwrapped.config.half_lengths
    i, j = graph.complete_edges(40).T
    d = bar_distance(poses[i], poses[j], h[i], h[j])
    expected = graph.complete_edges(40)[d <= 0.6]
    np.testing.assert_array_equal(env.unwrapped.edges, expected)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_bars": 10},
        {"scenario": "paper_simulation"},
        {"n_bars": 30, "spawn_size": 5.0, "spawn_gap": 0.2},  # crowded: many rejected candidates
        # bars up to 0.6 m half length need 6 substeps under the anti-tunnelling rule
        {"n_bars": 8, "half_length": [0.1, 0.5, 0.2, 0.6, 0.3, 0.4, 0.2, 0.5], "substeps": 6},
    ],
)
def test_spawn_sampler_gives_the_same_poses_with_either_distance_test(kwargs):
    from barswarm_env.scenarios import first_clear_numpy, sample_poses

    cfg = make_config(**kwargs)
    for seed in range(20):
        fast = sample_poses(cfg, np.random.default_rng(seed), kernels.first_clear)
        ref = sample_poses(cfg, np.random.default_rng(seed), first_clear_numpy)
        np.testing.assert_array_equal(fast, ref)


def test_first_clear_against_shapely():
    rng = np.random.default_rng(3)
    placed = np.column_stack((rng.uniform(-2, 2, (6, 2)), rng.uniform(-1.5, 1.5, 6)))
    h_placed = rng.uniform(0.2, 0.5, 6)
    lines = [
        shapely.LineString([p[:2] - h * np.array([np.cos(p[2]), np.sin(p[2])]),
                            p[:2] + h * np.array([np.cos(p[2]), np.sin(p[2])])])
        for p, h in zip(placed, h_placed)
    ]  # fmt: skip
    outcomes = set()
    for trial in range(30):
        cand = np.column_stack((rng.uniform(-2.5, 2.5, (16, 2)), rng.uniform(-1.5, 1.5, 16)))
        h_new, gap = 0.3, (0.25, 0.8, 3.0)[trial % 3]
        expected = -1
        for c, p in enumerate(cand):
            u = h_new * np.array([np.cos(p[2]), np.sin(p[2])])
            seg = shapely.LineString([p[:2] - u, p[:2] + u])
            distances = [seg.distance(line) for line in lines]
            assert min(abs(d - gap) for d in distances) > 1e-9, "test data must not sit on the gap boundary"
            if min(distances) >= gap:
                expected = c
                break
        assert kernels.first_clear(cand, placed, h_new, h_placed, gap) == expected
        outcomes.add(min(expected, 1))
    assert outcomes == {-1, 0, 1}  # no candidate clear, the first one, a later one
