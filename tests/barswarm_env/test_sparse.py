"""The numpy step path without N x N arrays: nearest neighbours from edge lists, blocked pair distances, memory."""

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import shapely

import barswarm_env
from barswarm_env import graph, make_config
from barswarm_env.geometry import unit
from barswarm_env.observations import _nearest_dense, _nearest_sparse, nearest_neighbors
from barswarm_env.snapshot import all_pair_distances, pair_distance_extremes, pair_distances
from tests.support.hang import HANG_TIMEOUT  # noqa: E402


def _oracle(n, edges, d, k):
    """Each agent's k nearest by (distance, index), pair by pair in plain Python."""
    nbrs = [[] for _ in range(n)]
    for (i, j), dij in zip(edges.tolist(), d.tolist()):
        nbrs[i].append((dij, j))
        nbrs[j].append((dij, i))
    return [sorted(row)[:k] for row in nbrs]


@pytest.mark.parametrize("n", [20, 80])
@pytest.mark.parametrize("density", [0.02, 0.3, 1.0])
def test_nearest_neighbors_dense_and_sparse_paths_equal_the_oracle(density, n):
    rng = np.random.default_rng(int(density * 100))
    k = 5
    pairs = graph.complete_edges(n)
    edges = pairs[rng.random(len(pairs)) < density]
    d = rng.integers(0, 4, len(edges)) * 0.25  # few distinct values: many exact ties
    expected = _oracle(n, edges, d, k)
    for path in (_nearest_dense, _nearest_sparse, nearest_neighbors):
        idx, dist = path(n, edges, d, k)
        for a in range(n):
            got = [(dist[a, s], idx[a, s]) for s in range(k) if np.isfinite(dist[a, s])]
            assert got == expected[a], (path.__name__, a)
        assert np.isinf(dist[~np.isfinite(dist)]).all()


def test_nearest_neighbors_without_edges():
    idx, dist = nearest_neighbors(1000, np.zeros((0, 2), np.int64), np.zeros(0), 3)
    assert idx.shape == dist.shape == (1000, 3) and np.isinf(dist).all()


def _random_state(rng, n, spread):
    st = np.zeros((n, 6))
    st[:, :2] = rng.uniform(-spread, spread, (n, 2))
    st[:, 2] = rng.uniform(-np.pi / 2, np.pi / 2, n)
    return st


@pytest.mark.parametrize("n", [2, 3, 50, 301])
def test_pair_distance_extremes_equal_all_pairs(n):
    cfg = make_config(n_bars=n, half_length=list(np.linspace(0.1, 0.4, n)))
    st = _random_state(np.random.default_rng(n), n, 3.0)
    theta = st[:, 2]
    _, d = all_pair_distances(st, theta, cfg)
    for block in (1, 7, n, 2**16):
        assert pair_distance_extremes(st, theta, cfg, block) == (d.min(), d.max())


def test_pair_distance_extremes_against_shapely_and_nan():
    n = 40
    cfg = make_config(n_bars=n)
    st = _random_state(np.random.default_rng(1), n, 2.0)
    h = cfg.half_lengths
    ends = [st[k, :2] + s * h[k] * unit(st[k, 2]) for k in range(n) for s in (-1, 1)]
    lines = [shapely.LineString([ends[2 * k], ends[2 * k + 1]]) for k in range(n)]
    d = [lines[i].distance(lines[j]) for i, j in graph.complete_edges(n)]
    lo, hi = pair_distance_extremes(st, st[:, 2], cfg, block=5)
    assert lo == pytest.approx(min(d), abs=1e-12) and hi == pytest.approx(max(d), abs=1e-12)
    st[7, 0] = np.nan
    assert all(math.isnan(v) for v in pair_distance_extremes(st, st[:, 2], cfg, block=5))


def test_blocked_pair_distances_are_bit_identical():
    rng = np.random.default_rng(2)
    n = 500
    st = _random_state(rng, n, 4.0)
    h = rng.uniform(0.1, 0.5, n)
    u = unit(st[:, 2])
    i, j = graph.complete_edges(n).T
    whole = pair_distances(st[:, :2], u, h, i, j, block=len(i))
    np.testing.assert_array_equal(pair_distances(st[:, :2], u, h, i, j, block=997), whole)


DENSE_BYTES_20K = 20_000 * 20_000 * 8  # one N x N float64 matrix: 3.2 GB

_PEAK_SCRIPT = textwrap.dedent(
    """
    import json, math
    import numpy as np
    from barswarm_env import make_config
    from barswarm_env.observations import ObservationLayout
    from barswarm_env.snapshot import NumpyBackend

    def peak():  # VmHWM: this address space's peak (ru_maxrss would include the parent's, across fork)
        with open("/proc/self/status") as fh:
            return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmHWM:"))

    n = 20_000
    cfg = make_config(n_bars=n, topology="proximity", spawn_size=6 * math.sqrt(n / 10))
    rng = np.random.default_rng(0)
    st = np.zeros((n, 6))
    st[:, :2] = rng.uniform(-cfg.spawn_size / 2, cfg.spawn_size / 2, (n, 2))
    st[:, 2] = rng.uniform(-3, 3, n)
    backend = NumpyBackend(cfg, ObservationLayout(cfg.n_slots))
    before = peak()
    snap = backend.snapshot(st, None)
    print(json.dumps({"growth_bytes": peak() - before, "before_bytes": before, "edges": len(snap.edges)}))
    """
)


def test_numpy_proximity_snapshot_memory_is_far_below_a_dense_matrix():
    """N = 20,000 at the paper's density: the step's peak grows by far less than one N x N matrix.

    The former path built all 2e8 pairs and a dense matrix (several GB). VmHWM is the
    kernel's count of the process's peak resident pages, not a timing.
    """
    if not os.path.exists("/proc/self/status"):
        pytest.skip("needs Linux's /proc/self/status (VmHWM)")
    root = os.path.dirname(os.path.dirname(os.path.abspath(barswarm_env.__file__)))  # the package under test
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}
    out = subprocess.run(
        [sys.executable, "-c", _PEAK_SCRIPT], capture_output=True, text=True, check=True, env=env, timeout=HANG_TIMEOUT
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["edges"] > 10_000
    assert result["before_bytes"] > 50e6  # the interpreter with numpy: the measure works
    assert result["growth_bytes"] < DENSE_BYTES_20K / 10
