"""The trunk index finds what a brute-force scan of every bar-trunk pair finds, distances by shapely."""

import numpy as np
import pytest
import shapely

from barswarm_env.scenarios.orchard.layout import plant
from barswarm_env.scenarios.orchard.trunk_sensing import TrunkIndex, nearest_trunks
from tests.support.shapely_oracle import bar_segment

TRUNK_RADIUS = 0.1


def _swarm(rng, n):
    poses = np.column_stack((rng.uniform(-8, 8, (n, 2)), rng.uniform(-np.pi, np.pi, n)))
    return poses, rng.uniform(0.2, 0.5, n)


def _brute_force(poses, h, trunks, radius, m):
    ids = np.full((len(poses), m), -1)
    dist = np.full((len(poses), m), np.inf)
    for i, (pose, hk) in enumerate(zip(poses, h)):
        seg = bar_segment(pose, hk)
        d = np.array([seg.distance(shapely.Point(c)) - TRUNK_RADIUS for c in trunks])
        near = [k for k in np.lexsort((np.arange(len(d)), d)) if d[k] <= radius][:m]
        ids[i, : len(near)] = near
        dist[i, : len(near)] = d[near]
    return ids, dist


@pytest.mark.parametrize("seed", range(4))
def test_nearest_trunks_match_a_brute_force_scan(seed):
    rng = np.random.default_rng(seed)
    layout = plant(
        rng,
        n_rows=5,
        trees_per_row=10,
        row_spacing=3.0,
        tree_spacing=1.5,
        trunk_radius=TRUNK_RADIUS,
        trunk_jitter=0.3,
        gap_probability=0.2,
    )
    poses, h = _swarm(rng, 40)
    radius, m = 1.5, 4
    index = TrunkIndex(layout.trunks, radius + h.max() + TRUNK_RADIUS)
    ids, dist = nearest_trunks(poses, h, index, TRUNK_RADIUS, radius, m)
    want_ids, want_dist = _brute_force(poses, h, layout.trunks, radius, m)
    np.testing.assert_array_equal(ids, want_ids)
    np.testing.assert_allclose(dist, want_dist, rtol=0, atol=1e-12)
    assert (ids >= 0).any() and (ids < 0).any()  # the case has both sensed trunks and empty slots


def test_candidates_cover_every_trunk_within_one_cell():
    rng = np.random.default_rng(9)
    trunks, points = rng.uniform(-5, 5, (300, 2)), rng.uniform(-5, 5, (50, 2))
    cell = 1.2
    owner, trunk = TrunkIndex(trunks, cell).candidates(points)
    found = set(zip(owner.tolist(), trunk.tolist()))
    near = np.linalg.norm(points[:, None] - trunks[None], axis=-1) <= cell
    assert {(int(i), int(k)) for i, k in zip(*np.nonzero(near))} <= found
    assert len(found) == len(owner)  # no pair twice


def test_no_trunks_and_small_cells():
    poses, h = _swarm(np.random.default_rng(0), 3)
    ids, dist = nearest_trunks(poses, h, TrunkIndex(np.zeros((0, 2)), 5.0), TRUNK_RADIUS, 1.0, 2)
    assert (ids == -1).all() and np.isinf(dist).all()
    with pytest.raises(ValueError, match="cell"):
        nearest_trunks(poses, h, TrunkIndex(np.zeros((1, 2)), 0.5), TRUNK_RADIUS, 1.0, 2)
    with pytest.raises(ValueError, match="cell"):
        TrunkIndex(np.zeros((1, 2)), 0.0)
