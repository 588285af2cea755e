"""Tests for barswarm_env.geometry against outside oracles.

Oracles: shapely's exact segment distance, central finite differences, and the
geometric properties stated in the paper (Properties 1-3) and docs/paper-departures.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from barswarm_env.geometry import bar_distance, bar_distance_grad, closest_points, wrap_angle

HALF_PI = 0.5 * math.pi


# ----------------------------------------------------------------- helpers
def endpoints(pose, h):
    """Endpoints (A, B), each [..., 2], of bars computed independently of the package."""
    pose = np.asarray(pose, dtype=float)
    h = np.asarray(h, dtype=float)[..., None]
    u = np.stack((np.cos(pose[..., 2]), np.sin(pose[..., 2])), axis=-1)
    return pose[..., :2] - h * u, pose[..., :2] + h * u


def shapely_lines(pose, h):
    a, b = endpoints(pose, h)
    a, b = np.broadcast_arrays(a, b)
    return shapely.linestrings(np.stack((a, b), axis=-2).reshape(-1, 2, 2)).reshape(a.shape[:-1])


def shapely_distance(pose_i, pose_j, h_i, h_j):
    """Exact segment distance by shapely, vectorised over leading dimensions."""
    pose_i, pose_j = np.broadcast_arrays(np.asarray(pose_i, float), np.asarray(pose_j, float))
    h_i, h_j = np.broadcast_arrays(
        np.broadcast_to(np.asarray(h_i, float), pose_i.shape[:-1]),
        np.broadcast_to(np.asarray(h_j, float), pose_j.shape[:-1]),
    )
    return shapely.distance(shapely_lines(pose_i, h_i), shapely_lines(pose_j, h_j))


def random_pairs(n, seed, box=2.0, h_range=(0.01, 1.5)):
    rng = np.random.default_rng(seed)
    pose_i = np.column_stack((rng.uniform(-box, box, (n, 2)), rng.uniform(-4, 4, n)))
    pose_j = np.column_stack((rng.uniform(-box, box, (n, 2)), rng.uniform(-4, 4, n)))
    h_i = rng.uniform(*h_range, n)
    h_j = rng.uniform(*h_range, n)
    return pose_i, pose_j, h_i, h_j


def pose_from_endpoints(a, b):
    """(pose, half length) of the bar from a to b (end A = a, end B = b)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    v = b - a
    return np.array([*(0.5 * (a + b)), math.atan2(v[1], v[0])]), 0.5 * float(np.hypot(*v))


# ---------------------------------------------------------- vs shapely
def test_distance_matches_shapely_on_random_pairs():
    pose_i, pose_j, h_i, h_j = random_pairs(6000, seed=0)
    d = bar_distance(pose_i, pose_j, h_i, h_j)
    ref = shapely_distance(pose_i, pose_j, h_i, h_j)
    assert d.shape == (6000,)
    assert (ref == 0).sum() > 100, "the sample should contain crossing pairs"
    assert np.max(np.abs(d - ref)) < 1e-9


def test_distance_matches_shapely_near_contact():
    """Pairs in a small box with long bars: many crossings and near misses."""
    pose_i, pose_j, h_i, h_j = random_pairs(6000, seed=1, box=0.3, h_range=(0.05, 0.6))
    d = bar_distance(pose_i, pose_j, h_i, h_j)
    ref = shapely_distance(pose_i, pose_j, h_i, h_j)
    assert np.max(np.abs(d - ref)) < 1e-9


def _deg(a, b, h_i, h_j):
    return (np.array(a, float), np.array(b, float), h_i, h_j)


c7, s7 = math.cos(0.7), math.sin(0.7)
DEGENERATE = {
    "crossing": _deg((0, 0, 0.3), (0.1, 0.05, 1.7), 0.5, 0.4),
    "crossing_X": _deg((0, 0, math.pi / 4), (0, 0, -math.pi / 4), 1.0, 1.0),
    "touching_endpoints_colinear": _deg((0, 0, 0), (1.5, 0, 0), 1.0, 0.5),
    "touching_endpoints_angled": _deg((0, 0, 0), (1 + 0.5 * math.cos(1.0), 0.5 * math.sin(1.0), 1.0), 1.0, 0.5),
    "T_junction": _deg((0, 0, 0), (0.3, 0.5, HALF_PI), 1.0, 0.5),
    "T_gap": _deg((0, 0, 0), (0.3, 0.7, HALF_PI), 1.0, 0.5),
    "endpoint_to_interior": _deg((0, 0, 0), (2.0, 0, HALF_PI), 1.0, 1.0),
    "parallel_overlapping": _deg((0, 0, 0), (0.5, 0.3, 0), 1.0, 1.0),
    "parallel_overlapping_flipped": _deg((0, 0, 0), (0.5, 0.3, math.pi), 1.0, 1.0),
    "parallel_offset": _deg((0, 0, 0), (3, 0.3, 0), 1.0, 1.0),
    "parallel_offset_diagonal": _deg((0, 0, 0.7), (3 * c7 - 0.3 * s7, 3 * s7 + 0.3 * c7, 0.7), 1.0, 0.8),
    "colinear_disjoint": _deg((0, 0, 0), (3.5, 0, 0), 1.0, 1.0),
    "colinear_disjoint_diagonal": _deg((0, 0, 0.7), (3.5 * c7, 3.5 * s7, 0.7 - math.pi), 1.0, 1.0),
    "colinear_overlapping": _deg((0, 0, 0), (1.2, 0, 0), 1.0, 1.0),
    "colinear_nested": _deg((0, 0, 0), (0.2, 0, 0), 1.0, 0.3),
    "identical": _deg((0.3, -0.2, 0.9), (0.3, -0.2, 0.9), 0.5, 0.5),
    "identical_flipped": _deg((0.3, -0.2, 0.9), (0.3, -0.2, 0.9 - math.pi), 0.5, 0.5),
    "unequal_half_lengths": _deg((0, 0, 0.2), (1, 2, -1.1), 0.1, 3.0),
    "unequal_crossing": _deg((0, 0, 0.2), (0.0, 0.05, -1.1), 0.1, 3.0),
    "very_short": _deg((0, 0, 0.2), (1e-3, 2e-3, 1.0), 1e-6, 1e-7),
    "very_short_far": _deg((0, 0, 0.2), (0.5, 0.5, 1.0), 1e-9, 1e-9),
    "very_short_vs_long": _deg((0, 0, 0.0), (0.3, 0.01, 1.0), 1.0, 1e-8),
}


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_cases_match_shapely(name):
    pose_i, pose_j, h_i, h_j = DEGENERATE[name]
    ref = float(shapely_distance(pose_i, pose_j, h_i, h_j))
    for a, b, ha, hb in ((pose_i, pose_j, h_i, h_j), (pose_j, pose_i, h_j, h_i)):
        d = bar_distance(a, b, ha, hb)
        assert np.shape(d) == ()
        assert abs(float(d) - ref) < 1e-9, (name, float(d), ref)


@pytest.mark.parametrize(
    "name",
    [
        "crossing",
        "crossing_X",
        "touching_endpoints_colinear",
        "touching_endpoints_angled",
        "T_junction",
        "colinear_overlapping",
        "colinear_nested",
        "identical",
        "identical_flipped",
        "unequal_crossing",
    ],
)
def test_degenerate_zero_distance_cases(name):
    pose_i, pose_j, h_i, h_j = DEGENERATE[name]
    assert float(shapely_distance(pose_i, pose_j, h_i, h_j)) == 0.0
    assert float(bar_distance(pose_i, pose_j, h_i, h_j)) < 1e-12


def test_nearly_parallel_crossing_bars_have_zero_distance():
    """Bars that cross at a tiny angle share a point, so the exact distance is 0.

    Bar j is bar i (h = 1) rotated by ``angle`` about a point at ``offset`` along bar i.
    """
    h = 1.0
    bad = []
    for angle in (1e-4, 1e-5, 2e-6, 9e-7, 5e-7, 1.2e-7, 1e-8):
        for offset in (0.0, 0.3, -0.6):
            pivot = np.array([offset, 0.0])
            c, s = math.cos(angle), math.sin(angle)
            mid_j = pivot + np.array([[c, -s], [s, c]]) @ (-pivot)
            pose_i = np.array([0.0, 0.0, 0.0])
            pose_j = np.array([*mid_j, angle])
            assert float(shapely_distance(pose_i, pose_j, h, h)) == 0.0
            d = float(bar_distance(pose_i, pose_j, h, h))
            if d >= 1e-9:
                bad.append((angle, offset, d))
    assert not bad, f"crossing bars reported apart, (angle, offset, bar_distance): {bad}"


def test_known_degenerate_values():
    """A few values that are obvious by hand (independent of shapely too)."""
    cases = {
        "T_gap": 0.2,
        "endpoint_to_interior": 1.0,
        "parallel_overlapping": 0.3,
        "parallel_offset": math.hypot(1.0, 0.3),
        "parallel_offset_diagonal": math.hypot(3 - 1.8, 0.3),
        "colinear_disjoint": 1.5,
        "colinear_disjoint_diagonal": 1.5,
    }
    for name, expected in cases.items():
        pose_i, pose_j, h_i, h_j = DEGENERATE[name]
        assert float(bar_distance(pose_i, pose_j, h_i, h_j)) == pytest.approx(expected, abs=1e-12), name


# ------------------------------------------------------------ broadcasting
def loop_distance(pose_i, pose_j, h_i, h_j):
    pose_i, pose_j = np.broadcast_arrays(np.asarray(pose_i, float), np.asarray(pose_j, float))
    shape = pose_i.shape[:-1]
    h_i = np.broadcast_to(np.asarray(h_i, float), shape)
    h_j = np.broadcast_to(np.asarray(h_j, float), shape)
    out = np.empty(shape)
    for idx in np.ndindex(shape):
        out[idx] = float(bar_distance(pose_i[idx], pose_j[idx], float(h_i[idx]), float(h_j[idx])))
    return out


def test_broadcast_single_against_many():
    rng = np.random.default_rng(5)
    pose_i = np.array([0.1, -0.2, 0.4])
    pose_j = np.column_stack((rng.uniform(-1, 1, (5, 2)), rng.uniform(-2, 2, 5)))
    h_j = rng.uniform(0.1, 0.8, 5)
    for hi, hj in ((0.5, 0.3), (0.5, h_j)):
        d = bar_distance(pose_i, pose_j, hi, hj)
        assert d.shape == (5,)
        np.testing.assert_allclose(d, loop_distance(pose_i, pose_j, hi, hj), atol=1e-12)
        np.testing.assert_allclose(d, shapely_distance(pose_i, pose_j, hi, hj), atol=1e-9)
        d_rev = bar_distance(pose_j, pose_i, hj, hi)
        assert d_rev.shape == (5,)
        np.testing.assert_allclose(d_rev, d, atol=1e-12)


def test_broadcast_outer_product():
    rng = np.random.default_rng(6)
    pose_i = np.concatenate((rng.uniform(-1, 1, (4, 1, 2)), rng.uniform(-2, 2, (4, 1, 1))), axis=-1)
    pose_j = np.concatenate((rng.uniform(-1, 1, (1, 6, 2)), rng.uniform(-2, 2, (1, 6, 1))), axis=-1)
    h_i = rng.uniform(0.1, 0.8, (4, 1))
    h_j = rng.uniform(0.1, 0.8, (1, 6))
    for hi, hj in ((0.3, 0.4), (h_i, h_j), (h_i, 0.25), (0.6, h_j)):
        d = bar_distance(pose_i, pose_j, hi, hj)
        assert d.shape == (4, 6)
        np.testing.assert_allclose(d, loop_distance(pose_i, pose_j, hi, hj), atol=1e-12)
        np.testing.assert_allclose(d, shapely_distance(pose_i, pose_j, hi, hj), atol=1e-9)
        dd, gi, gj = bar_distance_grad(pose_i, pose_j, hi, hj)
        assert dd.shape == (4, 6) and gi.shape == (4, 6, 3) and gj.shape == (4, 6, 3)
        ci, cj = closest_points(pose_i, pose_j, hi, hj)
        assert ci.shape == (4, 6, 2) and cj.shape == (4, 6, 2)


def test_bad_pose_shape_raises():
    with pytest.raises(ValueError, match="shape"):
        bar_distance(np.zeros(2), np.zeros(3), 0.3, 0.3)


# ----------------------------------------------------------------- gradient
def finite_difference_grad(pose_i, pose_j, h_i, h_j, eps=1e-6):
    gi = np.empty(pose_i.shape)
    gj = np.empty(pose_j.shape)
    for k in range(3):
        e = np.zeros(3)
        e[k] = eps
        gi[..., k] = (bar_distance(pose_i + e, pose_j, h_i, h_j) - bar_distance(pose_i - e, pose_j, h_i, h_j)) / (
            2 * eps
        )
        gj[..., k] = (bar_distance(pose_i, pose_j + e, h_i, h_j) - bar_distance(pose_i, pose_j - e, h_i, h_j)) / (
            2 * eps
        )
    return gi, gj


def test_gradient_matches_finite_differences():
    pose_i, pose_j, h_i, h_j = random_pairs(5000, seed=7)
    d, gi, gj = bar_distance_grad(pose_i, pose_j, h_i, h_j)
    np.testing.assert_allclose(d, bar_distance(pose_i, pose_j, h_i, h_j), atol=0)
    keep = d > 1e-3
    assert keep.sum() > 4000
    fi, fj = finite_difference_grad(pose_i, pose_j, h_i, h_j)
    assert np.max(np.abs(gi - fi)[keep]) < 1e-6
    assert np.max(np.abs(gj - fj)[keep]) < 1e-6


def test_gradient_matches_finite_differences_parallel_and_unequal():
    """Parallel-but-offset bars (closest points at an end) and unequal lengths."""
    rng = np.random.default_rng(8)
    n = 500
    theta = rng.uniform(-3, 3, n)
    pose_i = np.column_stack((rng.uniform(-1, 1, (n, 2)), theta))
    shift = rng.uniform(1.0, 3.0, n)
    u = np.column_stack((np.cos(theta), np.sin(theta)))
    nrm = np.column_stack((-np.sin(theta), np.cos(theta)))
    # j is parallel (or antiparallel), shifted along the axis beyond overlap and sideways
    pose_j = np.column_stack(
        (
            pose_i[:, :2] + shift[:, None] * u + rng.uniform(0.1, 0.5, (n, 1)) * nrm,
            theta + np.pi * rng.integers(0, 2, n),
        )
    )
    h_i = rng.uniform(0.1, 0.4, n)
    h_j = rng.uniform(0.1, 0.4, n)
    d, gi, gj = bar_distance_grad(pose_i, pose_j, h_i, h_j)
    np.testing.assert_allclose(d, shapely_distance(pose_i, pose_j, h_i, h_j), atol=1e-9)
    keep = d > 1e-3
    fi, fj = finite_difference_grad(pose_i, pose_j, h_i, h_j)
    assert np.max(np.abs(gi - fi)[keep]) < 1e-6
    assert np.max(np.abs(gj - fj)[keep]) < 1e-6


def crossing_pairs(n, seed):
    """Random pairs of non-parallel bars that certainly cross at a shared interior point."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 2))
    th_i = rng.uniform(-3, 3, n)
    th_j = th_i + rng.uniform(0.2, np.pi - 0.2, n)
    h_i = rng.uniform(0.1, 1.0, n)
    h_j = rng.uniform(0.1, 1.0, n)
    s_i = rng.uniform(-0.9, 0.9, n) * h_i  # signed offset of the crossing point from the midpoint
    s_j = rng.uniform(-0.9, 0.9, n) * h_j
    p_i = x - s_i[:, None] * np.column_stack((np.cos(th_i), np.sin(th_i)))
    p_j = x - s_j[:, None] * np.column_stack((np.cos(th_j), np.sin(th_j)))
    return np.column_stack((p_i, th_i)), np.column_stack((p_j, th_j)), h_i, h_j


def test_gradient_zero_where_distance_zero():
    pose_i, pose_j, h_i, h_j = crossing_pairs(2000, seed=9)
    assert np.all(shapely_distance(pose_i, pose_j, h_i, h_j) == 0)
    d, gi, gj = bar_distance_grad(pose_i, pose_j, h_i, h_j)
    assert np.all(d == 0)
    assert np.all(gi == 0) and np.all(gj == 0)
    # and for every degenerate case the package reports at exactly zero distance
    for pose_a, pose_b, ha, hb in DEGENERATE.values():
        d, gi, gj = bar_distance_grad(pose_a, pose_b, ha, hb)
        if d == 0:
            assert np.all(gi == 0) and np.all(gj == 0)


def test_closest_points_realise_distance_and_lie_on_segments():
    pose_i, pose_j, h_i, h_j = random_pairs(3000, seed=10)
    d = bar_distance(pose_i, pose_j, h_i, h_j)
    c_i, c_j = closest_points(pose_i, pose_j, h_i, h_j)
    np.testing.assert_allclose(np.linalg.norm(c_i - c_j, axis=-1), d, atol=1e-9)
    on_i = shapely.distance(shapely.points(c_i), shapely_lines(pose_i, h_i))
    on_j = shapely.distance(shapely.points(c_j), shapely_lines(pose_j, h_j))
    assert np.max(on_i) < 1e-9 and np.max(on_j) < 1e-9


def test_closest_points_degenerate_cases():
    for name, (pose_i, pose_j, h_i, h_j) in DEGENERATE.items():
        d = float(shapely_distance(pose_i, pose_j, h_i, h_j))
        c_i, c_j = closest_points(pose_i, pose_j, h_i, h_j)
        assert abs(float(np.linalg.norm(c_i - c_j)) - d) < 1e-9, name
        assert shapely.Point(c_i).distance(shapely_lines(pose_i, h_i).item()) < 1e-9, name
        assert shapely.Point(c_j).distance(shapely_lines(pose_j, h_j).item()) < 1e-9, name


# ------------------------------------------------------- hypothesis properties
coord = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
half = st.floats(0.01, 2.0, allow_nan=False, allow_infinity=False)
poses = st.tuples(coord, coord, angle).map(lambda t: np.array(t, dtype=float))
PROP = settings(
    max_examples=300, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)


@PROP
@given(poses, poses, half, half)
def test_property_symmetry(pose_i, pose_j, h_i, h_j):
    d_ij = float(bar_distance(pose_i, pose_j, h_i, h_j))
    d_ji = float(bar_distance(pose_j, pose_i, h_j, h_i))
    assert abs(d_ij - d_ji) <= 1e-12
    assert abs(d_ij - float(shapely_distance(pose_i, pose_j, h_i, h_j))) <= 1e-9


@PROP
@given(poses, poses, half, half, angle, coord, coord)
def test_property_rigid_motion_invariance(pose_i, pose_j, h_i, h_j, phi, tx, ty):
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])

    def move(p):
        return np.array([*(rot @ p[:2] + (tx, ty)), p[2] + phi])

    d0 = float(bar_distance(pose_i, pose_j, h_i, h_j))
    d1 = float(bar_distance(move(pose_i), move(pose_j), h_i, h_j))
    assert abs(d0 - d1) <= 1e-9


@PROP
@given(poses, poses, half, half, st.sampled_from([(1, 0), (0, 1), (1, 1), (-1, 0), (3, -2)]))
def test_property_theta_plus_pi_invariance(pose_i, pose_j, h_i, h_j, k):
    d0 = float(bar_distance(pose_i, pose_j, h_i, h_j))
    qi = pose_i + (0, 0, k[0] * math.pi)
    qj = pose_j + (0, 0, k[1] * math.pi)
    assert abs(float(bar_distance(qi, qj, h_i, h_j)) - d0) <= 1e-9


@PROP
@given(poses, poses, half, half)
def test_properties_1_and_3_and_unit_gradient(pose_i, pose_j, h_i, h_j):
    d, gi, gj = bar_distance_grad(pose_i, pose_j, h_i, h_j)
    d = float(d)
    # Property 1: grad_{p_i} d = -grad_{p_j} d
    np.testing.assert_allclose(gi[:2], -gj[:2], atol=1e-15)
    # Property 3: (p_i - p_j) . grad_{p_i} d >= 0. When 0 < d < 1e-9 the normal
    # w / d is the direction of a vector made of rounding errors, so skip it there.
    dp = pose_i[:2] - pose_j[:2]
    if d == 0 or d > 1e-9:
        assert float(dp @ gi[:2]) >= -1e-12
    # |grad_p d| = 1 wherever d > 0 (above 1e-150: below it w.w underflows to subnormals)
    if d > 1e-150:
        assert abs(float(np.linalg.norm(gi[:2])) - 1.0) <= 1e-9
        assert abs(float(np.linalg.norm(gj[:2])) - 1.0) <= 1e-9


@PROP
@given(poses, poses, half, half)
# bars crossing at their common midpoint at a tiny angle (see the nearly-parallel test)
@example(np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.2e-7]), 1.0, 1.0)
def test_property_2_distance_at_most_midpoint_distance(pose_i, pose_j, h_i, h_j):
    d = float(bar_distance(pose_i, pose_j, h_i, h_j))
    assert d <= float(np.linalg.norm(pose_i[:2] - pose_j[:2])) + 1e-12


def one_sided_differences(pose_i, pose_j, h_i, h_j, eps):
    """Forward and backward differences of d along each of the 6 coordinates, shape (2, 6)."""
    d0 = float(bar_distance(pose_i, pose_j, h_i, h_j))
    out = np.empty((2, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = eps
        plus = float(bar_distance(pose_i + e[:3], pose_j + e[3:], h_i, h_j))
        minus = float(bar_distance(pose_i - e[:3], pose_j - e[3:], h_i, h_j))
        out[0, k] = (plus - d0) / eps
        out[1, k] = (d0 - minus) / eps
    return out


@PROP
@given(poses, poses, half, half)
def test_property_gradient_vs_finite_difference(pose_i, pose_j, h_i, h_j):
    d, gi, gj = bar_distance_grad(pose_i, pose_j, h_i, h_j)
    assume(float(d) > 1e-2)
    # Skip kinks (d is not differentiable where two closest pairs tie, e.g. parallel
    # bars whose projections overlap): there forward and backward differences differ.
    fwd, bwd = one_sided_differences(pose_i, pose_j, h_i, h_j, eps=1e-6)
    assume(np.max(np.abs(fwd - bwd)) < 1e-3)
    fi, fj = finite_difference_grad(pose_i, pose_j, h_i, h_j, eps=1e-6)
    np.testing.assert_allclose(gi, fi, atol=1e-5)
    np.testing.assert_allclose(gj, fj, atol=1e-5)


def test_gradient_at_parallel_overlap_is_a_generalised_gradient():
    """Parallel bars with overlapping projections: d is not differentiable in theta
    (erratum 2); each returned partial must lie between the one-sided derivatives."""
    rng = np.random.default_rng(13)
    for _ in range(200):
        theta = rng.uniform(-3, 3)
        h_i, h_j = rng.uniform(0.2, 1.0, 2)
        u = np.array([math.cos(theta), math.sin(theta)])
        nrm = np.array([-u[1], u[0]])
        p_i = rng.uniform(-1, 1, 2)
        along = rng.uniform(-0.5, 0.5) * min(h_i, h_j)  # projections overlap
        p_j = p_i + along * u + rng.uniform(0.1, 1.0) * nrm
        pose_i = np.array([*p_i, theta])
        pose_j = np.array([*p_j, theta + math.pi * rng.integers(0, 2)])
        d, gi, gj = bar_distance_grad(pose_i, pose_j, h_i, h_j)
        assert float(d) == pytest.approx(float(shapely_distance(pose_i, pose_j, h_i, h_j)), abs=1e-9)
        g = np.concatenate((gi, gj))
        fwd, bwd = one_sided_differences(pose_i, pose_j, h_i, h_j, eps=1e-7)
        lo, hi = np.minimum(fwd, bwd), np.maximum(fwd, bwd)
        assert np.all(g >= lo - 1e-5) and np.all(g <= hi + 1e-5), (g, fwd, bwd)


# ----------------------------- docs/paper-departures.md, point 1 (Lemma 1)
def lemma1_distance(a_i, b_i, a_j, b_j):
    """The paper's Lemma 1: eq. 2 line parameters, clamped independently (eq. 4), then eq. 5."""
    dot = lambda x, y: np.einsum("...k,...k->...", x, y)  # noqa: E731
    d_i, d_j, d_ij = b_i - a_i, b_j - a_j, a_j - a_i
    den = dot(d_i, d_i) * dot(d_j, d_j) - dot(d_i, d_j) ** 2
    t_ij = (dot(d_i, d_ij) * dot(d_j, d_j) - dot(d_j, d_ij) * dot(d_i, d_j)) / den
    t_ji = -(dot(d_j, d_ij) * dot(d_i, d_i) - dot(d_i, d_ij) * dot(d_i, d_j)) / den
    t_ij, t_ji = np.clip(t_ij, 0, 1), np.clip(t_ji, 0, 1)
    return np.linalg.norm(d_i * t_ij[..., None] - d_j * t_ji[..., None] - d_ij, axis=-1)


def test_lemma1_shortcut_is_wrong_but_bar_distance_is_right():
    rng = np.random.default_rng(11)
    n = 20000
    a_i, b_i, a_j, b_j = (rng.uniform(0, 4, (n, 2)) for _ in range(4))
    ref = shapely.distance(shapely.linestrings(np.stack((a_i, b_i), 1)), shapely.linestrings(np.stack((a_j, b_j), 1)))
    apart = ref > 0
    assert apart.sum() > n // 2

    shortcut = lemma1_distance(a_i, b_i, a_j, b_j)
    wrong = np.abs(shortcut - ref) > 1e-9
    # The independent clamp never underestimates (it picks some pair of points) ...
    assert np.all(shortcut >= ref - 1e-9)
    # ... but disagrees on most non-intersecting pairs, sometimes by a lot.
    assert wrong[apart].mean() > 0.5
    assert np.max(shortcut - ref) > 1.0
    # Sanity check of the shortcut itself: for crossing pairs it does give 0.
    assert np.max(shortcut[~apart]) < 1e-9

    # bar_distance, fed the same segments as (midpoint, angle, half length), agrees everywhere.
    def to_pose(a, b):
        v = b - a
        return np.column_stack((0.5 * (a + b), np.arctan2(v[:, 1], v[:, 0]))), 0.5 * np.linalg.norm(v, axis=1)

    pose_i, h_i = to_pose(a_i, b_i)
    pose_j, h_j = to_pose(a_j, b_j)
    assert np.max(np.abs(bar_distance(pose_i, pose_j, h_i, h_j) - ref)) < 1e-9


# --------------------------------------------------------------- wrap_angle
SPECIAL_ANGLES = [
    0.0,
    HALF_PI,
    -HALF_PI,
    math.pi,
    -math.pi,
    1.5 * math.pi,
    -1.5 * math.pi,
    2 * math.pi,
    HALF_PI + 1e-15,
    -HALF_PI + 1e-15,
    -HALF_PI - 1e-15,
    1e3,
    -1e3,
    1e-300,
    -1e-300,
]


def check_wrapped(theta, w):
    theta, w = np.asarray(theta, float), np.asarray(w, float)
    assert w.shape == theta.shape
    assert np.all(w > -HALF_PI) and np.all(w <= HALF_PI)
    k = (theta - w) / math.pi
    assert np.all(np.abs(k - np.round(k)) <= 1e-9 * np.maximum(1.0, np.abs(theta)))


def test_wrap_angle_special_values():
    assert float(wrap_angle(-HALF_PI)) == HALF_PI
    assert float(wrap_angle(HALF_PI)) == HALF_PI
    assert float(wrap_angle(0.0)) == 0.0
    assert abs(float(wrap_angle(math.pi))) < 1e-15
    theta = np.array(SPECIAL_ANGLES)
    check_wrapped(theta, wrap_angle(theta))


def test_wrap_angle_array_and_idempotent():
    theta = np.random.default_rng(12).uniform(-50, 50, (7, 11))
    w = wrap_angle(theta)
    check_wrapped(theta, w)
    np.testing.assert_allclose(wrap_angle(w), w, atol=1e-15)


@settings(max_examples=500, deadline=None, derandomize=True, database=None)
@given(st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False))
def test_wrap_angle_property(theta):
    check_wrapped(theta, wrap_angle(theta))


@pytest.mark.parametrize("kind", ["random", "parallel", "colinear", "identical", "crossing", "not_finite"])
def test_segment_distance_is_segment_closests_distance_bit_for_bit(kind):
    """The numpy step's component form against ``segment_closest`` (itself tested against shapely above):
    the same bytes, for every kind of pair, NaN, inf and zero lengths included."""
    from barswarm_env.geometry import segment_closest, segment_distance

    rng = np.random.default_rng(["random", "parallel", "colinear", "identical", "crossing", "not_finite"].index(kind))
    for _ in range(40):
        p = int(rng.integers(1, 50))
        p_i, p_j = rng.uniform(-1, 1, (p, 2)), rng.uniform(-1, 1, (p, 2))
        t_i, t_j = rng.uniform(-2, 2, p), rng.uniform(-2, 2, p)
        h_i, h_j = rng.uniform(0.05, 0.5, p), rng.uniform(0.05, 0.5, p)
        if kind == "parallel":
            t_j = t_i.copy()
        elif kind == "colinear":
            t_j = t_i.copy()
            p_j = p_i + np.column_stack((np.cos(t_i), np.sin(t_i))) * rng.uniform(-1, 1, (p, 1))
        elif kind == "identical":
            p_j, t_j, h_j = p_i.copy(), t_i.copy(), h_i.copy()
        elif kind == "crossing":  # the midpoints on each other: every pair with distinct angles crosses
            p_j = p_i.copy()
        elif kind == "not_finite":
            for arr in (p_i, p_j, t_i, h_i, h_j):
                arr.flat[rng.integers(arr.size)] = rng.choice([np.nan, np.inf, 0.0])
        with np.errstate(all="ignore"):
            u_i = np.column_stack((np.cos(t_i), np.sin(t_i)))
            u_j = np.column_stack((np.cos(t_j), np.sin(t_j)))
            expected = segment_closest(p_i, u_i, h_i, p_j, u_j, h_j)[0]
            d = segment_distance(*p_i.T, *u_i.T, h_i, *p_j.T, *u_j.T, h_j)
        assert d.dtype == expected.dtype and d.shape == expected.shape
        assert d.tobytes() == expected.tobytes()
    if kind == "crossing":
        assert (d == 0).any()


def test_wrap_angles_is_wrap_angle_bit_for_bit():
    """The step's in-place form against ``wrap_angle`` (tested above): the same bytes, a new array."""
    from barswarm_env.geometry import wrap_angles

    rng = np.random.default_rng(0)
    half = 0.5 * np.pi
    special = np.array([half, -half, 3 * half, -3 * half, np.pi, -np.pi, 0.0, -0.0, 1e-17 - half, np.nan, np.inf])
    for theta in (rng.uniform(-50, 50, 1000), special, np.zeros(0)):
        with np.errstate(invalid="ignore"):
            got, expected = wrap_angles(theta), wrap_angle(theta)
        assert got is not theta and got.tobytes() == expected.tobytes()


def test_segment_distance_in_chunks_is_segment_closests_distance_bit_for_bit():
    """A batch larger than ``CHUNK_PAIRS`` (computed in chunks through one workspace): the same bytes."""
    from barswarm_env.ends_distance import CHUNK_PAIRS
    from barswarm_env.geometry import segment_closest, segment_distance

    rng = np.random.default_rng(1)
    p = 2 * CHUNK_PAIRS + 123
    p_i, p_j = rng.uniform(-1, 1, (p, 2)), rng.uniform(-1, 1, (p, 2))
    u_i, u_j = (np.column_stack((np.cos(t), np.sin(t))) for t in rng.uniform(-2, 2, (2, p)))
    h_i, h_j = rng.uniform(0.05, 0.5, (2, p))
    expected = segment_closest(p_i, u_i, h_i, p_j, u_j, h_j)[0]
    assert segment_distance(*p_i.T, *u_i.T, h_i, *p_j.T, *u_j.T, h_j).tobytes() == expected.tobytes()
