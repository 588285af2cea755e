"""J's floor: no configuration of E edges has J below E times one edge's least potential."""

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from barswarm_env.config import BarSwarmConfig
from barswarm_env.metrics import barrier_of, edge_potential_floor, pair_potential


@pytest.mark.parametrize("barrier", ["centreline", "clearance"])
def test_floor_is_the_minimum_of_the_pair_potential_on_a_dense_grid(barrier):
    cfg = BarSwarmConfig(barrier=barrier)
    offset, _ = barrier_of(cfg)
    d = np.linspace(offset + 1e-6, 5.0, 2_000_001)
    grid_min = pair_potential(d, cfg.attraction, cfg.repulsion, *barrier_of(cfg)).min()
    floor = edge_potential_floor(cfg)
    assert floor <= grid_min + 1e-12
    assert floor == pytest.approx(grid_min, rel=1e-9)


@pytest.mark.parametrize("barrier", ["centreline", "clearance"])
def test_no_spawn_has_j_below_the_floor(barrier):
    n = 4
    floor = edge_potential_floor(BarSwarmConfig(barrier=barrier))
    for seed in range(50):
        env = barswarm_v0.parallel_env(n_bars=n, spawn_size=1.5, spawn_gap=0.05, barrier=barrier)
        env.reset(seed=seed)
        assert env.unwrapped.swarm_metrics()["lyapunov"] >= n * (n - 1) / 2 * floor
