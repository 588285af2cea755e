"""J's floor: no configuration of E edges has J below E times one edge's least potential."""

import numpy as np
import pytest

from barswarm_env import barswarm_v0, make_config
from barswarm_env.metrics import barrier_of, edge_potential_floor, pair_potential


@pytest.mark.parametrize("barrier", ["centreline", "clearance"])
def test_floor_is_the_minimum_of_the_pair_potential_on_a_dense_grid(barrier):
    cfg = make_config(barrier=barrier)
    offset, _ = barrier_of(cfg)
    d = np.linspace(offset + 1e-6, 5.0, 2_000_001)
    grid_min = pair_potential(d, cfg.attraction, cfg.repulsion, *barrier_of(cfg)).min()
    floor = edge_potential_floor(cfg)
    assert floor <= grid_min + 1e-12
    assert floor == pytest.approx(grid_min, rel=1e-9)


@pytest.mark.parametrize("barrier", ["centreline", "clearance"])
def test_no_spawn_has_j_below_the_floor(barrier):
    n = 4
    floor = edge_potential_floor(make_config(barrier=barrier))
    for seed in range(50):
        env = barswarm_v0.parallel_env(n_bars=n, spawn_size=1.5, spawn_gap=0.05, barrier=barrier)
        env.reset(seed=seed)
        assert env.unwrapped.swarm_metrics()["lyapunov"] >= n * (n - 1) / 2 * floor


@pytest.mark.parametrize("topology", ["complete", "proximity"])
def test_no_policy_beats_the_reported_bound(topology):
    from baselines.evaluation import evaluate, named_entry

    config = make_config(scenario="paper_experiment", topology=topology, max_cycles=200)
    episodes = evaluate(
        [(config, [named_entry("expert"), named_entry("point_mass"), named_entry("random")])], [9301, 9302]
    )
    bounds = [e.row["j_reduction_bound"] for e in episodes if np.isfinite(e.row["j_reduction_bound"])]
    assert bounds and all(b <= 1.0 for b in bounds)  # 1 only when the final graph has no edge left
    if topology == "complete":
        assert all(b < 1.0 for b in bounds)
    for e in episodes:
        if np.isfinite(e.row["j_reduction_bound"]):
            assert e.row["j_reduction"] <= e.row["j_reduction_bound"] + 1e-12
    # three bars on the complete graph end in the triangle of rest distances: the expert reaches its bound
    if topology == "complete":
        expert = [e.row for e in episodes if e.row["policy"] == "expert"]
        assert any(r["j_reduction"] == pytest.approx(r["j_reduction_bound"], abs=1e-3) for r in expert)
