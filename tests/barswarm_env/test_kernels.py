"""The compiled backend computes what the numpy reference computes (and the reference what shapely says)."""

import math

import numpy as np
import pytest
import shapely

from barswarm_env import barswarm_v0, graph, kernels, make_config, snapshot
from barswarm_env.columns import KERNEL_COLUMNS
from barswarm_env.geometry import bar_distance, segment_closest
from barswarm_env.observations import NEIGHBOR, ObservationLayout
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



def test_numpy_segment_closest_is_the_scalar_kernel_bit_for_bit():
    """``geometry.segment_closest`` (numpy, vectorised) and ``kernels.closest`` (compiled, scalar) give the same
    (d, t, u, w) to the last bit, on random pairs and on crossing, identical, parallel, colinear and touching ones."""
    rng = np.random.default_rng(6)
    n = 2000
    p = rng.uniform(-1, 1, (n, 2, 2))
    th = rng.uniform(-np.pi, np.pi, (n, 2))
    h = rng.uniform(0.05, 0.8, (n, 2))
    p[:5, 0], th[:5, 0], h[:5] = 0.0, 0.0, 0.5
    p[:5, 1] = ((0.0, 0.0), (0.0, 0.0), (0.3, 0.0), (0.0, 0.4), (1.0, 0.0))
    th[:5, 1] = (np.pi / 2, 0.0, 0.0, 0.0, 0.0)  # crossing, identical, colinear, parallel, end to end
    u = np.stack((np.cos(th), np.sin(th)), -1)
    d, t, s, w = segment_closest(p[:, 0], u[:, 0], h[:, 0], p[:, 1], u[:, 1], h[:, 1])
    want = np.array([kernels.closest(*p[k, 0], *u[k, 0], h[k, 0], *p[k, 1], *u[k, 1], h[k, 1]) for k in range(n)])
    got = np.concatenate((np.stack((d, t, s), axis=1), w), axis=1)
    np.testing.assert_array_equal(got, want)
    assert np.sum(d == 0.0) >= 2 and np.sum(d > 0.0) > n / 2

def _proximity_layout(rng, n, layout):
    """Midpoints (n, 2): the paper's density, clusters with empty cells between, or exact ties."""
    side = 6.0 * np.sqrt(n / 10)  # the paper's density (benchmarks.bench_step.spawn_size)
    if layout == "uniform":
        return rng.uniform(-side / 2, side / 2, (n, 2))
    if layout == "clusters":  # three dense clusters far apart (empty cells between) and strays
        centres = np.array([[-3 * side, 0.0], [0.0, 2 * side], [4 * side, -side]])
        pos = centres[rng.integers(0, 3, n)] + rng.normal(0, 0.6, (n, 2))
        pos[: n // 10] = rng.uniform(-5 * side, 5 * side, (n // 10, 2))
        return pos
    # "ties": a lattice of exactly representable coordinates, many equal distances
    k = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(k) * 0.75, np.arange(k) * 0.5), -1).reshape(-1, 2)
    return grid[rng.permutation(len(grid))[:n]]


@pytest.mark.parametrize("spread", [0.5, 3.0, 20.0])
def test_grid_candidates_equal_brute_force(spread):
    rng = np.random.default_rng(int(spread * 10))
    pos = rng.uniform(-spread, spread, (300, 2))
    h = rng.uniform(0.1, 0.4, 300)
    ci, cj = kernels.grid_candidates(pos, h, 0.7)
    np.testing.assert_array_equal(np.stack((ci, cj), 1), graph.proximity_candidates(pos, h, 0.7))


@pytest.mark.parametrize("layout", ["uniform", "clusters", "ties"])
@pytest.mark.parametrize("n", [3, 64, 65, 400, 3000])
def test_numpy_grid_candidates_equal_kernel_and_definition(n, layout):
    """graph.proximity_candidates (brute force to 64 bars, numpy grid above) = the kernel = the definition."""
    rng = np.random.default_rng(n)
    pos = _proximity_layout(rng, n, layout)
    h = rng.uniform(0.1, 0.4, n) if layout != "ties" else np.full(n, 0.25)
    got = graph.proximity_candidates(pos, h, 0.5)
    ci, cj = kernels.grid_candidates(pos, h, 0.5)
    np.testing.assert_array_equal(got, np.stack((ci, cj), 1))
    if n <= 400:  # the definition, pair by pair
        i, j = graph.complete_edges(n).T
        lim = 0.5 + h[i] + h[j]
        within = (pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 <= lim * lim
        np.testing.assert_array_equal(got, graph.complete_edges(n)[within])
    assert len(got) > 0 or n < 10


@pytest.mark.parametrize("layout", ["uniform", "clusters", "ties"])
@pytest.mark.parametrize("n", [10, 65, 300, 2000])
def test_proximity_backends_agree_at_scale(n, layout):
    """The numpy (grid + edge-list observations) and numba proximity snapshots agree, ties included."""
    cfg = make_config(n_bars=n, topology="proximity", interaction_radius=0.6, observed_neighbors=4)
    layout_ = ObservationLayout(cfg.n_slots)
    fast, ref = NumbaBackend(cfg, layout_), NumpyBackend(cfg, layout_)
    rng = np.random.default_rng(n + len(layout))
    st = _state(rng, n, 1.0)
    st[:, :2] = _proximity_layout(rng, n, layout)
    if layout == "ties":
        st[:, 2] = 0.0  # parallel bars on a lattice: equal distances to several neighbours
    a, b = fast.snapshot(st, None), ref.snapshot(st, None)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_allclose(a.edge_d, b.edge_d, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.shares, b.shares, rtol=1e-10)
    assert a.lyapunov == pytest.approx(b.lyapunov, rel=1e-12)
    np.testing.assert_allclose(a.obs, b.obs, rtol=1e-6, atol=1e-6)
    present = layout_.neighbor_block(b.obs)[..., NEIGHBOR.present]
    assert present.any() and not present.all()  # some slots full, some empty


@pytest.mark.parametrize("topology", ["complete", "proximity"])
def test_backends_agree_on_exact_ties_at_the_last_slot(topology):
    """60 bars cross bar 0 (distance exactly 0) and 3 slots: both keep the 3 lowest indices.

    The dense numpy path chose among the tied neighbours by argpartition, which does
    not keep index order, so its observations differed from the kernel's.
    """
    n, m = 300, 60
    for seed in range(3):
        rng = np.random.default_rng(seed)
        st = np.zeros((n, 6))
        st[1 : m + 1, 0] = np.linspace(-0.3, 0.3, m)
        st[1 : m + 1, 2] = np.pi / 2
        st[m + 1 :, 0] = 10 + 3 * np.arange(n - m - 1)
        st = st[rng.permutation(n)]
        cfg = make_config(n_bars=n, topology=topology, observed_neighbors=3)
        layout = ObservationLayout(cfg.n_slots)
        static = graph.static_edges(cfg, rng)
        a = NumbaBackend(cfg, layout).snapshot(st, static)
        b = NumpyBackend(cfg, layout).snapshot(st, static)
        np.testing.assert_allclose(a.obs, b.obs, rtol=1e-6, atol=1e-6)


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
        # and max_torque >= torque_hold * max_force * 0.6 = 6
        {"n_bars": 8, "half_length": [0.1, 0.5, 0.2, 0.6, 0.3, 0.4, 0.2, 0.5], "substeps": 6, "max_torque": 6.0},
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


def test_clipped_kernel_is_the_numpy_test():
    """``kernels.clipped`` (the numba step's out-of-bounds test) against ``actions.clipped`` and the definition."""
    from barswarm_env.actions import clipped

    rng = np.random.default_rng(0)
    cases = [np.zeros((3, 3)), np.full((2, 4), 1.0), np.full((2, 4), -1.0), np.array([[1.0 + 1e-12, 0.0, 0.0]])]
    for _ in range(200):
        act = rng.uniform(-1.2, 1.2, (int(rng.integers(1, 6)), 3))
        if rng.random() < 0.3:
            act[tuple(rng.integers(0, s) for s in act.shape)] = rng.choice([np.nan, np.inf, -np.inf])
        cases.append(act)
    for act in cases:
        expected = bool(np.all(np.isfinite(act)) and np.any(np.abs(act) > 1.0))  # the definition
        assert kernels.clipped(act, -1.0, 1.0) is expected
        assert clipped(act, -1.0, 1.0) is expected


def test_widest_edge_is_the_largest_edge_distance_as_max_gives_it():
    """The aggregation record's bound on the complete graph: ``Snapshot.widest_edge`` against ``edge_d.max()``."""
    cfg = make_config(n_bars=8)
    layout = ObservationLayout(cfg.n_slots)
    fast = NumbaBackend(cfg, layout)
    rng = np.random.default_rng(3)
    static = graph.static_edges(cfg, rng)
    for spread in (0.2, 1.0, 5.0):
        snap = fast.snapshot(_state(rng, cfg.n_bars, spread), static)
        assert snap.widest_edge == snap.edge_d.max()
    st = _state(rng, cfg.n_bars, 1.0)
    st[2, 0] = np.nan  # a NaN distance: max() is NaN, and so is the kernel's widest edge
    assert np.isnan(fast.snapshot(st, static).widest_edge)


def test_proximity_spread_bound_is_diameter_bounds_then_the_all_pairs_maximum():
    """The aggregation record's test on the compiled proximity graph (``Snapshot.spread_bound``, computed in the
    snapshot's call) against ``kernels.diameter_bounds`` called alone and, where it decides, against the brute
    force all-pairs maximum (shapely's distances); the three answers 1, 0 and -1 all occur."""
    n = 12
    cfg = make_config(n_bars=n, topology="proximity", interaction_radius=0.8, aggregation_diameter=2.0)
    fast = NumbaBackend(cfg, ObservationLayout(cfg.n_slots))
    rng = np.random.default_rng(11)
    seen = set()
    for spread in (0.3, 0.6, 0.9, 1.2, 2.0, 4.0) * 5:
        st = _state(rng, n, spread)
        snap = fast.snapshot(st, None)
        alone = kernels.diameter_bounds(np.ascontiguousarray(st[:, :2]), snap.theta, fast.h, cfg.aggregation_diameter)
        assert snap.spread_bound == alone
        seen.add(alone)
        if alone >= 0:
            bars = [
                shapely.LineString([st[k, :2] - h * u, st[k, :2] + h * u])
                for k, h, u in zip(range(n), fast.h, np.stack((np.cos(snap.theta), np.sin(snap.theta)), axis=1))
            ]
            widest = max(bars[i].distance(bars[j]) for i in range(n) for j in range(i + 1, n))
            assert bool(alone) == (widest > cfg.aggregation_diameter)
    assert seen == {-1, 0, 1}


@pytest.mark.parametrize("spread", [0.5, 2.0, 6.0])
def test_proximity_edges_are_the_candidates_within_range(spread):
    """``kernels.proximity_edges`` against its definition: ``grid_candidates`` filtered by ``edge_distances``."""
    rng = np.random.default_rng(7)
    n, radius = 40, 0.6
    pos = rng.uniform(-spread, spread, (n, 2))
    angle = rng.uniform(-3 * np.pi, 3 * np.pi, n)  # unwrapped, as the world reports it
    h = rng.uniform(0.1, 0.4, n)
    theta = np.array([kernels.wrap(a) for a in angle])
    ux, uy = np.array([math.cos(t) for t in theta]), np.array([math.sin(t) for t in theta])
    ci, cj = kernels.grid_candidates(pos, h, radius)
    d = np.empty(len(ci))
    kernels.edge_distances(pos, ux, uy, h, ci, cj, d)
    keep = d <= radius
    state = np.zeros((n, 6))
    cols = KERNEL_COLUMNS
    state[:, cols[0]], state[:, cols[1]], state[:, cols[2]] = pos[:, 0], pos[:, 1], angle
    short = snapshot.edge_buffers(len(ci) - 1)
    assert kernels.proximity_edges(state, cols, h, radius, *short) == -len(ci)  # too short: the count it needs
    ei, ej, edges = snapshot.edge_buffers(len(ci))
    m = kernels.proximity_edges(state, cols, h, radius, ei, ej, edges)
    assert m == keep.sum() > 0
    np.testing.assert_array_equal(ei[:m], ci[keep])
    np.testing.assert_array_equal(ej[:m], cj[keep])
    np.testing.assert_array_equal(edges[:m], np.stack((ci[keep], cj[keep]), axis=1))


def test_proximity_edge_buffers_grow_to_a_crowd():
    """The numba backend's edge buffers start at ``EDGES_PER_BAR`` per bar: a crowd with more edges grows them
    and gets every edge (against the numpy backend's)."""
    n = 30
    cfg = make_config(n_bars=n, topology="proximity", interaction_radius=5.0, observed_neighbors=3)
    layout = ObservationLayout(cfg.n_slots)
    st = _state(np.random.default_rng(1), n, 0.5)
    fast = NumbaBackend(cfg, layout)
    assert len(fast._edge_buffers[0]) < n * (n - 1) // 2
    a, b = fast.snapshot(st, None), NumpyBackend(cfg, layout).snapshot(st, None)
    assert len(a.edges) == n * (n - 1) // 2
    np.testing.assert_array_equal(a.edges, b.edges)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_bars": 10},  # complete, 9 slots: each edge's sin and cos computed once (per_edge)
        {"n_bars": 30, "observed_neighbors": 9},  # 435 edges for 270 slots: the slots' own sin and cos
        {"n_bars": 25, "topology": "proximity", "interaction_radius": 0.8, "observed_neighbors": 4},
        {"n_bars": 8, "consensus": "nematic"},
    ],
)
def test_slot_orientations_are_the_math_librarys_bit_for_bit(kwargs):
    """Oracle: Python's ``math.sin`` / ``math.cos`` (the library the kernel calls) of theta_j - theta_i for the
    neighbours the definition picks (nearest first, ties by index), cast to float32; and the paper's (or the
    nematic) consensus term in J from the numpy reference, whichever way the kernel shares the cos."""
    cfg = make_config(**kwargs)
    layout = ObservationLayout(cfg.n_slots)
    rng = np.random.default_rng(3)
    for _ in range(3):
        st = _state(rng, cfg.n_bars, 1.5)
        edges = None if cfg.topology == "proximity" else graph.complete_edges(cfg.n_bars)
        snap, ref = NumbaBackend(cfg, layout).snapshot(st, edges), NumpyBackend(cfg, layout).snapshot(st, edges)
        slots = layout.neighbor_block(snap.obs)
        for i in range(cfg.n_bars):
            near = sorted(
                (d, (j if i == a else a)) for (a, j), d in zip(snap.edges.tolist(), snap.edge_d.tolist()) if i in (a, j)
            )[: cfg.n_slots]
            for k, (_, j) in enumerate(near):
                dth = snap.theta[j] - snap.theta[i]
                want = np.array((math.sin(dth), math.cos(dth)), dtype=np.float32)
                np.testing.assert_array_equal(slots[i, k, NEIGHBOR.rel_orientation], want)
                assert np.signbit(slots[i, k, NEIGHBOR.rel_orientation]).tolist() == np.signbit(want).tolist()
        assert snap.lyapunov == pytest.approx(ref.lyapunov, rel=1e-10)


def test_frames_are_the_body_angles_cos_and_sin_bit_for_bit():
    """The refresh kernel takes a bar's frame (cos and sin of its body angle) from its wrapped orientation's when
    the angle is already wrapped. Oracle: Python's ``math.cos`` / ``math.sin`` of the body angle itself, rotating the
    world velocity into the own velocity and the neighbours' offsets, cast to float32; at angles already wrapped
    (0.0, -0.0, pi / 2, -pi / 2, inside) and not (beyond pi / 2, many turns)."""
    angles = [0.0, -0.0, 0.5 * math.pi, -0.5 * math.pi, 0.3, -1.2, 2.0, 5.0, -7.0, 1e-300, -1e-300, 100.0]
    n = len(angles)
    cfg = make_config(n_bars=n)
    layout = ObservationLayout(cfg.n_slots)
    rng = np.random.default_rng(4)
    st = _state(rng, n, 2.0)
    st[:, 2] = angles
    snap = NumbaBackend(cfg, layout).snapshot(st, graph.complete_edges(n))
    slots = layout.neighbor_block(snap.obs)
    for i, phi in enumerate(angles):
        c, s = math.cos(phi), math.sin(phi)
        vx, vy = st[i, 3], st[i, 4]
        want = np.array((c * vx + s * vy, c * vy - s * vx), dtype=np.float32)
        got = snap.obs[i, layout.own_velocity][:2]
        np.testing.assert_array_equal(got, want)
        assert np.signbit(got).tolist() == np.signbit(want).tolist()
        pairs = zip(snap.edges.tolist(), snap.edge_d.tolist())
        near = sorted((d, (j if i == a else a)) for (a, j), d in pairs if i in (a, j))
        for k, (_, j) in enumerate(near[: cfg.n_slots]):
            rx, ry = st[j, 0] - st[i, 0], st[j, 1] - st[i, 1]
            want = np.array((c * rx + s * ry, c * ry - s * rx), dtype=np.float32)
            np.testing.assert_array_equal(slots[i, k, NEIGHBOR.rel_position], want)
