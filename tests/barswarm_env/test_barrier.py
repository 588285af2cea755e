"""The clearance barrier (``barrier="clearance"``): J, its gradient, both backends, rest distance, validation.

Oracles: shapely for the segment distance, central finite differences for every
derivative, the numpy backend for the compiled one.
"""

import numpy as np
import pytest
import shapely

from barswarm_env import barswarm_v0, graph, kernels, make_config
from barswarm_env.metrics import (
    barrier_of,
    barrier_terms,
    cohesion_bound,
    consensus_potential,
    pair_force,
    pair_potential,
    rest_distance,
)
from barswarm_env.observations import ObservationLayout
from barswarm_env.snapshot import NumbaBackend, NumpyBackend
from baselines.swarm_law import swarm_law
from tests.support.shapely_oracle import bar_segment

FD_EPS = 1e-6


def _oracle_j(poses, h, cfg):
    """J with shapely distances and a plain loop over pairs (complete graph)."""
    offset, floor = barrier_of(cfg)
    total = 0.0
    for i in range(len(poses)):
        for j in range(i + 1, len(poses)):
            d = shapely.distance(bar_segment(poses[i], h[i]), bar_segment(poses[j], h[j]))
            total += pair_potential(d, cfg.attraction, cfg.repulsion, offset, floor)
            total += consensus_potential(poses[i, 2] - poses[j, 2], cfg.consensus_gain, cfg.consensus)
    return float(total)


def _clear_poses(rng, n, h, min_clearance):
    while True:
        poses = np.column_stack((rng.uniform(-1.2, 1.2, (n, 2)), rng.uniform(-1.4, 1.4, n)))
        d = [
            shapely.distance(bar_segment(poses[i], h[i]), bar_segment(poses[j], h[j]))
            for i in range(n)
            for j in range(i + 1, n)
        ]
        if min(d) > min_clearance:
            return poses


def test_pair_terms_are_the_derivative_of_the_potential_across_the_floor():
    a, b, offset, floor = 1.3, 0.03, 0.04, 0.002
    d = np.linspace(offset - 0.01, offset + 0.5, 4001)
    d = d[np.abs(d - offset - floor) > 1e-5]  # the floor itself is a kink of the second derivative only
    numeric = (pair_potential(d + FD_EPS, a, b, offset, floor) - pair_potential(d - FD_EPS, a, b, offset, floor)) / (
        2 * FD_EPS
    )
    np.testing.assert_allclose(pair_force(d, a, b, offset, floor), numeric, rtol=1e-6, atol=1e-4)
    # Continuous at the floor and finite at and below contact.
    value, _ = barrier_terms(
        np.array([offset + floor - 1e-12, offset + floor + 1e-12, offset, offset - 0.01]), b, offset, floor
    )
    assert value[0] == pytest.approx(value[1], rel=1e-8) and np.isfinite(value).all()
    # Centreline (0, 0) is the paper's b / d exactly.
    np.testing.assert_array_equal(pair_potential(d, a, b), 0.5 * a * d * d + b / d)


@pytest.mark.parametrize("consensus", ["paper", "nematic"])
def test_law_is_minus_the_gradient_of_clearance_j(consensus):
    """The state-form law with the clearance barrier = -grad J, J from shapely, by central differences."""
    rng = np.random.default_rng(21)
    cfg = make_config(n_bars=5, barrier="clearance", consensus=consensus, repulsion=0.03, attraction=0.8)
    h = rng.uniform(0.15, 0.4, cfg.n_bars)
    offset, floor = barrier_of(cfg)
    assert offset == pytest.approx(2 * cfg.bar_radius)
    adj = np.ones((5, 5), int) - np.eye(5, dtype=int)
    for _ in range(4):
        poses = _clear_poses(rng, cfg.n_bars, h, offset + 0.01)
        law = swarm_law(poses, h, adj, cfg.attraction, cfg.repulsion, cfg.consensus_gain, consensus, offset, floor)
        grad = np.zeros_like(poses)
        for i in range(cfg.n_bars):
            for k in range(3):
                e = np.zeros_like(poses)
                e[i, k] = FD_EPS
                grad[i, k] = (_oracle_j(poses + e, h, cfg) - _oracle_j(poses - e, h, cfg)) / (2 * FD_EPS)
        np.testing.assert_allclose(law, -grad, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_env_j_is_the_clearance_potential(embodiment):
    env = barswarm_v0.parallel_env(n_bars=6, barrier="clearance", embodiment=embodiment)
    env.reset(seed=4)
    base = env.unwrapped
    cfg = base.config
    assert cfg.barrier_offset == pytest.approx(2 * cfg.contact_radius)
    expected = _oracle_j(base.poses, cfg.half_lengths, cfg)
    assert base.swarm_metrics()["lyapunov"] == pytest.approx(expected, rel=1e-9)
    paper = barswarm_v0.parallel_env(n_bars=6, embodiment=embodiment)
    paper.reset(seed=4)
    assert paper.unwrapped.swarm_metrics()["lyapunov"] < expected  # b/(d - 2r) > b/d


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed (extra 'fast')")
@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_bars": 10, "barrier": "clearance"},
        {"n_bars": 20, "barrier": "clearance", "topology": "proximity", "interaction_radius": 0.8},
        {"n_bars": 8, "barrier": "clearance", "embodiment": "unicycle", "consensus": "nematic"},
    ],
)
def test_backends_agree_on_the_clearance_potential(kwargs):
    """Random states, many pairs closer than contact: the tangent continuation in both backends."""
    cfg = make_config(**kwargs)
    layout = ObservationLayout(cfg.n_slots)
    fast, ref = NumbaBackend(cfg, layout), NumpyBackend(cfg, layout)
    rng = np.random.default_rng(3)
    static = graph.static_edges(cfg, rng)
    below = 0
    for _ in range(5):
        st = np.zeros((cfg.n_bars, 6))
        st[:, :2] = rng.uniform(-1.0, 1.0, (cfg.n_bars, 2))
        st[:, 2] = rng.uniform(-4, 4, cfg.n_bars)
        a, b = fast.snapshot(st, static), ref.snapshot(st, static)
        below += int((b.edge_d < cfg.barrier_offset + cfg.clearance_floor).sum())
        np.testing.assert_allclose(a.shares, b.shares, rtol=1e-10)
        assert a.lyapunov == pytest.approx(b.lyapunov, rel=1e-12)
        assert np.isfinite(a.lyapunov)
    assert below > 0


def test_rest_distance_and_cohesion_bound():
    paper = make_config()
    assert rest_distance(paper) == pytest.approx((paper.repulsion / paper.attraction) ** (1 / 3))
    cfg = make_config(barrier="clearance", attraction=0.7, repulsion=0.05)
    d_star = rest_distance(cfg)
    assert d_star > cfg.barrier_offset
    assert pair_force(d_star, cfg.attraction, cfg.repulsion, *barrier_of(cfg)) == pytest.approx(0.0, abs=1e-9)
    assert cohesion_bound(7, cfg) == pytest.approx(7 * (d_star + 2 * cfg.half_length))
    env = barswarm_v0.parallel_env(n_bars=7, barrier="clearance", attraction=0.7, repulsion=0.05)
    env.reset(seed=0)
    assert env.unwrapped.swarm_metrics()["cohesion_bound"] == pytest.approx(cohesion_bound(7, cfg))


def test_contact_radius_covers_the_robots():
    bar = make_config(barrier="clearance")
    assert bar.contact_radius == bar.bar_radius
    uni = make_config(barrier="clearance", embodiment="unicycle")
    assert uni.contact_radius == pytest.approx(uni.control_offset + uni.robot_radius + uni.coupling_backlash)
    assert make_config(embodiment="unicycle").barrier_offset == 0.0  # centreline: the paper's J


def test_barrier_config_errors_name_the_field():
    with pytest.raises(ValueError, match="barrier='thin'"):
        make_config(barrier="thin")
    with pytest.raises(ValueError, match="spawn_gap=0.041 is invalid with barrier=.clearance."):
        make_config(barrier="clearance", spawn_gap=0.041)
    with pytest.raises(ValueError, match="clearance_floor"):
        make_config(clearance_floor=0.0)
    make_config(spawn_gap=0.041)  # fine with the centreline barrier
