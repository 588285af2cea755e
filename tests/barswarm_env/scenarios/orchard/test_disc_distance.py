"""Bar-to-disc distance against shapely, and its gradient against finite differences."""

import numpy as np
import pytest
import shapely

from barswarm_env.scenarios.orchard.disc_distance import segment_disc_distance, segment_disc_distance_grad
from tests.support.shapely_oracle import bar_segment


def _random_cases(rng, n):
    pose = np.column_stack((rng.uniform(-2, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)))
    h = rng.uniform(0.05, 0.8, n)
    centre = rng.uniform(-2.5, 2.5, (n, 2))
    radius = rng.uniform(0.0, 0.3, n)
    return pose, h, centre, radius


def test_distance_matches_shapely():
    rng = np.random.default_rng(0)
    pose, h, centre, radius = _random_cases(rng, 400)
    got = segment_disc_distance(pose, h, centre, radius)
    want = [bar_segment(p, hk).distance(shapely.Point(c)) - r for p, hk, c, r in zip(pose, h, centre, radius)]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_broadcasts_bars_against_discs():
    rng = np.random.default_rng(1)
    pose, h, _, _ = _random_cases(rng, 5)
    centre, radius = rng.uniform(-2, 2, (7, 2)), rng.uniform(0, 0.2, 7)
    table = segment_disc_distance(pose[:, None], h[:, None], centre[None], radius[None])
    assert table.shape == (5, 7)
    for i in range(5):
        for j in range(7):
            assert table[i, j] == pytest.approx(segment_disc_distance(pose[i], h[i], centre[j], radius[j]), abs=1e-15)


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(2)
    pose, h, centre, radius = _random_cases(rng, 300)
    d, grad = segment_disc_distance_grad(pose, h, centre, radius)
    np.testing.assert_array_equal(d, segment_disc_distance(pose, h, centre, radius))
    eps = 1e-6
    for k in range(3):
        step = np.zeros(3)
        step[k] = eps
        fd = (
            segment_disc_distance(pose + step, h, centre, radius)
            - segment_disc_distance(pose - step, h, centre, radius)
        ) / (2 * eps)
        np.testing.assert_allclose(grad[:, k], fd, rtol=0, atol=1e-6)


def test_gradient_at_an_end_and_beside_the_middle():
    # disc straight beyond end B: moving the bar along +x closes the gap one for one, turning does not
    d, g = segment_disc_distance_grad(np.array([0.0, 0.0, 0.0]), 0.5, np.array([1.0, 0.0]), 0.1)
    assert d == pytest.approx(0.4)
    np.testing.assert_allclose(g, [-1.0, 0.0, 0.0], atol=1e-15)
    # disc beside the middle: only sideways motion changes the distance
    d, g = segment_disc_distance_grad(np.array([0.0, 0.0, 0.0]), 0.5, np.array([0.0, 1.0]), 0.1)
    assert d == pytest.approx(0.9)
    np.testing.assert_allclose(g, [0.0, -1.0, 0.0], atol=1e-15)


def test_centre_on_the_centreline_gives_zero_gradient():
    d, g = segment_disc_distance_grad(np.array([0.0, 0.0, 0.3]), 0.5, np.array([0.0, 0.0]), 0.1)
    assert d == pytest.approx(-0.1)
    np.testing.assert_array_equal(g, np.zeros(3))
