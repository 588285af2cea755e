"""Orchard layouts: rows where they should be, seeded jitter and gaps, trunks that never touch."""

import numpy as np
import pytest
import shapely

from barswarm_env.scenarios.orchard.layout import plant

BASE = dict(n_rows=4, trees_per_row=8, row_spacing=3.0, tree_spacing=1.5, trunk_radius=0.1)


def test_plain_grid_is_centred_and_regular():
    lay = plant(np.random.default_rng(0), **BASE)
    assert lay.trunks.shape == (32, 2)
    np.testing.assert_allclose(lay.rows_y, [-4.5, -1.5, 1.5, 4.5])
    np.testing.assert_allclose(lay.corridors_y, [-3.0, 0.0, 3.0])
    np.testing.assert_allclose(lay.trunks.mean(axis=0), [0.0, 0.0], atol=1e-12)
    row = lay.trunks[lay.trunks[:, 1] == lay.rows_y[0]]
    np.testing.assert_allclose(np.diff(np.sort(row[:, 0])), 1.5)
    assert (lay.row_start, lay.row_end) == (-5.25, 5.25)


def test_jitter_and_gaps_are_seeded_and_bounded():
    kw = dict(BASE, trunk_jitter=0.2, gap_probability=0.25)
    a = plant(np.random.default_rng(7), **kw)
    b = plant(np.random.default_rng(7), **kw)
    np.testing.assert_array_equal(a.trunks, b.trunks)
    assert not np.array_equal(a.trunks, plant(np.random.default_rng(8), **kw).trunks)
    counts = [len(plant(np.random.default_rng(s), **kw).trunks) for s in range(200)]
    assert np.mean(counts) == pytest.approx(32 * 0.75, rel=0.05)  # binomial(32, 0.75): sd of the mean 0.17
    plain = plant(np.random.default_rng(0), **BASE).trunks
    moved = plant(np.random.default_rng(3), **dict(BASE, trunk_jitter=0.2)).trunks
    assert np.abs(moved - plain).max() <= 0.2


def test_trunks_never_touch_at_the_largest_accepted_jitter():
    for seed in range(20):
        lay = plant(np.random.default_rng(seed), **dict(BASE, trunk_jitter=0.649))
        discs = [shapely.Point(c).buffer(lay.trunk_radius, 64) for c in lay.trunks]
        tree = shapely.STRtree(discs)
        pairs = tree.query(discs, predicate="intersects")
        assert np.all(pairs[0] == pairs[1])  # each disc meets only itself


def test_headlands_are_free_of_trunks():
    lay = plant(np.random.default_rng(0), **dict(BASE, headland=3.0, trunk_jitter=0.0))
    for side in (-1, 1):
        x0, x1, y0, y1 = lay.headland_box(side)
        assert x1 - x0 == pytest.approx(3.0)
        box = shapely.box(x0, y0, x1, y1)
        assert all(box.distance(shapely.Point(c)) >= lay.trunk_radius - 1e-12 for c in lay.trunks)
    with pytest.raises(ValueError, match="side"):
        lay.headland_box(0)


@pytest.mark.parametrize(
    "field, value, error",
    [
        ("n_rows", 0, ValueError),
        ("trees_per_row", 2.0, ValueError),
        ("trunk_radius", 0.0, ValueError),
        ("row_spacing", float("nan"), TypeError),
        ("tree_spacing", 0.2, ValueError),
        ("gap_probability", 1.0, ValueError),
        ("trunk_jitter", -0.1, ValueError),
        ("trunk_jitter", 0.65, ValueError),
        ("headland", True, TypeError),
    ],
)
def test_bad_arguments_name_the_field(field, value, error):
    with pytest.raises(error, match=field):
        plant(np.random.default_rng(0), **dict(BASE, **{field: value}))
