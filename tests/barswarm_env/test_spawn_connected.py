"""``spawn_connected``: the proximity topology starts with a connected interaction graph.

Oracles: shapely for every segment distance (links at most ``interaction_radius``,
no two bars closer than ``spawn_gap``), scipy's ``connected_components`` for
connectivity, and the default spawn itself (every other topology must be
unchanged bit for bit).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from scipy.sparse.csgraph import connected_components

from barswarm_env import NEIGHBOR, barswarm_v0
from barswarm_env.config import TOPOLOGIES

SEEDS = range(20)


def shapely_distances(poses, half_lengths):
    u = np.column_stack((np.cos(poses[:, 2]), np.sin(poses[:, 2])))
    h = np.asarray(half_lengths)[:, None]
    lines = shapely.linestrings(np.stack((poses[:, :2] - h * u, poses[:, :2] + h * u), axis=1))
    return shapely.distance(lines[:, None], lines[None, :])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_bars=2),
        dict(n_bars=3),
        dict(n_bars=5),
        dict(n_bars=10),
        dict(n_bars=5, interaction_radius=0.5, spawn_size=20.0),  # sparse: far from uniform luck
        dict(n_bars=4, half_length=[0.2, 0.5, 0.3, 0.4], embodiment="unicycle"),
    ],
)
def test_proximity_graph_at_reset_is_connected(kwargs):
    env = barswarm_v0.parallel_env(topology="proximity", spawn_connected=True, **kwargs)
    cfg = env.config
    n = cfg.n_bars
    for seed in SEEDS:
        env.reset(seed=seed)
        poses = env.poses
        d = shapely_distances(poses, cfg.half_lengths)
        off_diagonal = d[~np.eye(n, dtype=bool)]
        assert off_diagonal.min() >= cfg.spawn_gap - 1e-9
        assert np.all(np.abs(poses[:, :2]) <= cfg.spawn_size / 2)
        linked = (d <= cfg.interaction_radius) & ~np.eye(n, dtype=bool)
        assert connected_components(linked, directed=False)[0] == 1, seed
        assert np.array_equal(env.adjacency.astype(bool), linked)  # the env sees the same graph
        obs, _ = env.reset(seed=seed)  # every bar observes at least one neighbour at the start
        present = np.stack([env.obs_layout.neighbor_block(obs[a])[:, NEIGHBOR.present] for a in env.agents])
        assert np.all(present.sum(axis=(1, 2)) >= 1)


def test_connected_spawn_is_seeded():
    a = barswarm_v0.parallel_env(topology="proximity", spawn_connected=True, n_bars=6)
    b = barswarm_v0.parallel_env(topology="proximity", spawn_connected=True, n_bars=6)
    a.reset(seed=3)
    b.reset(seed=3)
    assert np.array_equal(a.poses, b.poses)
    b.reset(seed=4)
    assert not np.array_equal(a.poses, b.poses)


@pytest.mark.parametrize("topology", [t for t in TOPOLOGIES if t != "proximity"])
def test_other_topologies_keep_the_default_spawn_bit_for_bit(topology):
    on = barswarm_v0.parallel_env(topology=topology, spawn_connected=True)
    off = barswarm_v0.parallel_env(topology=topology)
    for seed in (0, 1, 2):
        on.reset(seed=seed)
        off.reset(seed=seed)
        assert np.array_equal(on.poses, off.poses)


def test_default_is_off():
    assert barswarm_v0.parallel_env().config.spawn_connected is False


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_spawn_connected_must_be_a_bool(value):
    with pytest.raises(TypeError, match=rf"spawn_connected={value!r} is invalid: must be True or False"):
        barswarm_v0.parallel_env(spawn_connected=value)


def test_spawn_gap_must_be_below_the_interaction_radius():
    with pytest.raises(ValueError, match=r"spawn_connected=True needs spawn_gap=1\.0 < interaction_radius=1\.0"):
        barswarm_v0.parallel_env(topology="proximity", spawn_connected=True, spawn_gap=1.0)
    barswarm_v0.parallel_env(topology="complete", spawn_connected=True, spawn_gap=1.0)  # not used there


def test_impossible_connected_spawn_names_the_fields():
    env = barswarm_v0.parallel_env(
        topology="proximity", spawn_connected=True, n_bars=40, spawn_size=1.0, half_length=0.3, spawn_gap=0.2
    )
    with pytest.raises(ValueError, match=r"spawn_connected: could not place bar \d+ of n_bars=40.*spawn_size=1\.0"):
        env.reset(seed=0)


def test_measurement_script_writes_json(tmp_path, capsys):
    from benchmarks import spawn_connectivity

    out = tmp_path / "spawn.json"
    spawn_connectivity.main(["--sizes", "3", "--resets", "5", "--out", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert json.loads(capsys.readouterr().out)["rows"] == rows
    assert [(r["n_bars"], r["spawn_connected"], r["resets"]) for r in rows] == [(3, False, 5), (3, True, 5)]
    assert rows[1]["no_edges"] == rows[1]["disconnected"] == 0
