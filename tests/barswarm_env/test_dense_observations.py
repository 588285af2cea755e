"""The numpy backend's dense observations against ``observations.build_observations`` (the per-slot reference).

``DenseObservations.build`` computes every slot field for every ordered pair, then gathers; the oracle is
``build_observations``, which gathers first: the same bytes for complete graphs, random dense graphs (a new
fixed graph per "episode", as the random topology draws), graphs rebuilt every call, NaN and inf distances;
``edge_cos`` (the paper's consensus term's cos) against numpy's cos of the edges' theta_i - theta_j.
"""

import numpy as np
import pytest

from barswarm_env import graph
from barswarm_env.dense_observations import DenseObservations, dense_applies
from barswarm_env.observations import FULL_SORT_MAX_N, ObservationLayout, build_observations


def _state(rng, n):
    position = rng.uniform(-3, 3, (n, 2))
    body_angle = rng.uniform(-20, 20, n)
    theta = rng.uniform(-np.pi / 2, np.pi / 2, n)
    velocity = rng.normal(0, 1, (n, 3))
    return position, body_angle, theta, velocity


@pytest.mark.parametrize("n, k", [(2, 1), (5, 4), (10, 9), (10, 3), (30, 9)])
@pytest.mark.parametrize("fixed", [True, False])
def test_dense_observations_are_build_observations_bit_for_bit(n, k, fixed):
    rng = np.random.default_rng(n * 10 + k)
    layout = ObservationLayout(k)
    width = layout.size + 2  # two scenario columns, zeros
    h = rng.uniform(0.1, 0.6, n)
    dense = DenseObservations(layout, n, width)
    dense.set_half_lengths(h)
    pairs = graph.complete_edges(n)
    for episode in range(4):
        edges = pairs if episode == 0 else pairs[rng.random(len(pairs)) < 0.6]
        for step in range(5):
            if not fixed and step:
                edges = pairs[rng.random(len(pairs)) < 0.7]
            position, body_angle, theta, velocity = _state(rng, n)
            d = rng.uniform(0.0, 2.0, len(edges))
            if step == 2:  # few distinct values: exact ties, ordered by index
                d = rng.integers(0, 4, len(edges)) * 0.25
            if step == 3 and len(d):
                d[0] = np.nan
            if step == 4 and len(d):
                d[-1] = np.inf
            if not dense_applies(n, len(edges), k):
                continue
            turn = np.array((np.cos(body_angle), np.sin(body_angle)))  # the frames, as the snapshot computes them
            bars = np.array((position[:, 1], position[:, 0], position[:, 1], theta))  # y, x, y, theta
            finite = bool(np.isfinite(d).all())  # as the snapshot knows it: then full rows skip the empty-slot test
            got = dense.build(bars, velocity, edges, d, turn, fixed, finite)
            expected = build_observations(layout, position, body_angle, theta, velocity, h, edges, d, width)
            assert got.dtype == expected.dtype and got.shape == expected.shape
            assert got.tobytes() == expected.tobytes(), (episode, step)
            # the paper's consensus term reads these: the cos of theta_i - theta_j, byte for byte
            i, j = np.asarray(edges, dtype=np.int64).reshape(-1, 2).T
            assert dense.edge_cos().tobytes() == np.cos(theta[i] - theta[j]).tobytes(), (episode, step)


def test_dense_applies_where_build_observations_sorts_whole_rows():
    assert dense_applies(10, 45, 9) and dense_applies(FULL_SORT_MAX_N, 1128, 9)
    assert not dense_applies(FULL_SORT_MAX_N + 1, 1176, 9)  # partitioned rows: the reference path
    assert dense_applies(FULL_SORT_MAX_N + 1, 1176, FULL_SORT_MAX_N + 1)  # every other bar observed
    assert not dense_applies(100, 200, 9)  # sparse: the edge-list sort
