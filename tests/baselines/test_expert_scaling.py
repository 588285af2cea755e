"""The expert beyond the paper's 10 bars: no contact at 30 bars, the sizing rule, the slot warning, the sweep.

Seeds 9301-9303 (tuning seeds, not the evaluation's held-out 1000 + k).
"""

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from barswarm_env.sizing import sized_kwargs
from baselines.evaluation.episode import run_episode
from baselines.evaluation.metrics import components, final_clusters
from baselines.expert_kernels import closest_to_slots
from baselines.policies import make_policy
from baselines.swarm_law import SwarmLawPolicy
from tests.support.hang import HANG_TIMEOUT  # noqa: E402

SEEDS = (9301, 9302, 9303)
#: Steps of the pinned N = 30 runs: the swarm aggregates in about 200 (10 s), so 400 also test rest.
CYCLES_30 = 400


def _expert_episode(seed, **kwargs):
    env = barswarm_v0.parallel_env(**kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every neighbour observed: the slot warning must not fire
        return env.unwrapped.config, run_episode(env, make_policy("expert", env, seed), seed)


@pytest.mark.parametrize("seed", SEEDS)
def test_expert_never_touches_at_30_bars_with_every_neighbour_observed(seed):
    cfg, record = _expert_episode(seed, **{**sized_kwargs(30), "max_cycles": CYCLES_30})
    s = record.summary
    assert cfg.observed_neighbors == 29 and cfg.barrier == "clearance"
    assert s["collisions"] == 0 and s["steps_in_contact"] == 0
    assert s["min_distance"] > 2 * cfg.bar_radius
    assert s["j_reduction"] >= 0.95
    assert s["final_diameter"] <= cfg.aggregation_diameter
    assert s["j_max_increase"] <= 1e-3


def test_paper_barrier_squeezes_30_bars_into_contact():
    """The diagnosis: on the centreline barrier, 29 neighbours' attraction pushes bars closer than 2 r."""
    kwargs = {**sized_kwargs(30, barrier="centreline"), "max_cycles": CYCLES_30}
    cfg, record = _expert_episode(SEEDS[0], **kwargs)
    assert record.summary["collisions"] > 0
    assert record.summary["min_distance"] < 2 * cfg.bar_radius + 1e-3


def test_sizing_rule():
    ten = sized_kwargs(10)
    paper = barswarm_v0.parallel_env(scenario="paper_simulation").unwrapped.config
    assert ten["spawn_size"] == paper.spawn_size and ten["max_cycles"] == paper.max_cycles
    assert ten["aggregation_diameter"] == paper.aggregation_diameter
    forty = sized_kwargs(40)
    assert forty["spawn_size"] == pytest.approx(12.0) and forty["max_cycles"] == 1000
    assert forty["aggregation_diameter"] == pytest.approx(2.0) and forty["observed_neighbors"] == 39
    assert sized_kwargs(3)["max_cycles"] == 500 and sized_kwargs(3)["aggregation_diameter"] == 1.0
    assert sized_kwargs(100)["max_cycles"] == math.ceil(500 * math.sqrt(10))
    cfg = barswarm_v0.parallel_env(**sized_kwargs(100)).unwrapped.config
    assert cfg.n_slots == 99 and cfg.barrier == "clearance"
    for bad in (1, 2.5, True):
        with pytest.raises(ValueError, match="n_bars"):
            sized_kwargs(bad)


def _steps(policy, env, n):
    obs, _ = env.reset(seed=1)
    for _ in range(n):
        obs, *_ = env.step(policy(obs))


def test_expert_warns_once_when_it_sees_fewer_slots_than_neighbours():
    env = barswarm_v0.parallel_env(n_bars=12, observed_neighbors=4)
    policy = SwarmLawPolicy(env)
    with pytest.warns(UserWarning, match="11 neighbours on the complete graph but its observation carries 4") as rec:
        _steps(policy, env, 5)
    assert len([w for w in rec if "SwarmLawPolicy" in str(w.message)]) == 1
    for kwargs in ({"n_bars": 12, "observed_neighbors": 11}, {"n_bars": 5}):  # every neighbour fits
        env = barswarm_v0.parallel_env(**kwargs)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            _steps(SwarmLawPolicy(env), env, 3)


def test_proximity_warning_follows_the_current_graph():
    # Ten bars in a tiny interaction radius: no bar has more than 2 neighbours at the start.
    env = barswarm_v0.parallel_env(n_bars=10, topology="proximity", interaction_radius=0.05, observed_neighbors=2)
    policy = SwarmLawPolicy(env)
    env.reset(seed=3)
    degree = np.bincount(env.unwrapped.edges.ravel(), minlength=10).max(initial=0)
    assert degree <= 2 and policy.check_slots() is False
    crowded = barswarm_v0.parallel_env(n_bars=10, topology="proximity", interaction_radius=5.0, observed_neighbors=2)
    policy = SwarmLawPolicy(crowded)
    crowded.reset(seed=3)
    with pytest.warns(UserWarning, match="proximity graph"):
        assert policy.check_slots() is True
    assert policy.check_slots() is False  # once


def test_compiled_closest_matches_numpy():
    rng = np.random.default_rng(8)
    rel = rng.normal(size=(6, 5, 2))
    th = rng.uniform(-3, 3, (6, 5))
    u_j = np.stack((np.cos(th), np.sin(th)), axis=-1)
    h_i, h_j = rng.uniform(0.1, 0.5, (6, 1)), rng.uniform(0.1, 0.5, (6, 5))
    disp = rng.normal(size=(6, 3, 3)) * 0.2
    disp[0, 0] = 0.0
    rel[1, 2] = 0.0  # identical, crossing bars
    fast = closest_to_slots(disp, rel, u_j, h_i, h_j, compiled=True)
    ref = closest_to_slots(disp, rel, u_j, h_i, h_j, compiled=False)
    for a, b in zip(fast, ref):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def _brute_components(n, edges):
    seen, count = set(), 0
    adj = {k: set() for k in range(n)}
    for i, j in edges:
        adj[i].add(j)
        adj[j].add(i)
    for start in range(n):
        if start in seen:
            continue
        count += 1
        stack = [start]
        while stack:
            k = stack.pop()
            if k not in seen:
                seen.add(k)
                stack.extend(adj[k] - seen)
    return count


def test_components_against_depth_first_search():
    rng = np.random.default_rng(2)
    for _ in range(50):
        n = int(rng.integers(1, 40))
        i, j = np.triu_indices(n, 1)
        keep = rng.random(len(i)) < rng.uniform(0, 0.15)
        edges = np.stack((i[keep], j[keep]), axis=1)
        assert components(n, edges) == _brute_components(n, edges.tolist())


def test_final_clusters_of_two_far_groups():
    env = barswarm_v0.parallel_env(n_bars=4, interaction_radius=0.5)
    env.reset(options={"poses": [[0, 0, 0], [0, 0.3, 0], [5, 0, 0], [5, 0.3, 0]]})
    assert final_clusters(env) == 2


def test_size_sweep_command_writes_a_table_and_plots(tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "baselines.evaluate", "--sizes", "3,4", "--episodes", "2", "--seed", "9301"]
    cmd += ["--env", "max_cycles=15", "--no-progress", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "sweep.json").read_text())
    assert data["sizes"] == [3, 4] and data["policies"] == ["expert", "expert_bare", "point_mass"]
    assert len(data["episodes"]) == 2 * 3 * 2
    assert {e["n_bars"] for e in data["episodes"]} == {3, 4}
    table = (out / "sweep.md").read_text().splitlines()
    assert len(table) == 2 + 2 * 3 and "time_to_aggregate" in table[0] and "clusters" in table[0]
    for metric in ("collisions", "j_reduction", "time_to_aggregate", "clusters", "final_diameter"):
        assert (out / f"sweep_{metric}.png").stat().st_size > 0
    assert data["env"]["4"]["observed_neighbors"] == 3 and data["env"]["4"]["max_cycles"] == 15


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--sizes", "3,x"], "--sizes '3,x' is invalid"),
        (["--sizes", "1"], "--sizes '1' is invalid"),
        (["--sizes", "3", "--n-bars", "5"], "--n-bars and --sizes are exclusive"),
        (["--sizes", "3", "--policies", "nope"], "unknown policy 'nope'"),
        (["--sizes", "3", "--env", "barrier=thin"], "barrier='thin' is invalid"),
    ],
)
def test_size_sweep_errors_are_one_line(argv, message, capsys):
    from baselines.evaluate import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("barswarm-eval: error:") and message in err and "\n" not in err


def test_merge_joins_chunks_of_the_same_sweep(tmp_path):
    from baselines.evaluation.sizes import main as sweep_main
    from baselines.evaluation.sizes import merge, sweep, write_sweep

    small = {"max_cycles": 10}
    for k, seeds in enumerate(((9301,), (9302,))):
        write_sweep(sweep([3], ["idle"], seeds, small, progress=False), tmp_path / f"c{k}", {"overrides": small})
    written = merge([tmp_path / "c0", tmp_path / "c1"], tmp_path / "all")
    data = json.loads(written[0].read_text())
    assert [e["seed"] for e in data["episodes"]] == [9301, 9302]
    assert "| 3 | idle | 2 |" in (tmp_path / "all" / "sweep.md").read_text()
    other = sweep([3], ["idle"], (9303,), {"max_cycles": 5}, progress=False)
    write_sweep(other, tmp_path / "other", {"overrides": {}})
    assert sweep_main(["--merge", str(tmp_path / "c0"), str(tmp_path / "other"), "--out", str(tmp_path / "x")]) == 2


#: Held-out evaluation seeds of the documented sweep (``barswarm-eval``'s default first seed).
HELD_OUT = range(1000, 1020)


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 10, 30, 100])
def test_documented_sweep_complete_graph(n):
    """docs/expert-at-scale.md, complete graph: no contact and aggregated in every episode (long: N = 100)."""
    from baselines.evaluation.sizes import sweep

    rows = sweep([n], ["expert"], HELD_OUT, {}, progress=False)
    cfg = barswarm_v0.parallel_env(**sized_kwargs(n)).unwrapped.config
    assert [r["collisions"] for r in rows] == [0] * len(rows)
    assert max(r["final_diameter"] for r in rows) <= cfg.aggregation_diameter
    assert all(math.isfinite(r["time_to_aggregate"]) for r in rows)
    assert min(r["j_reduction"] for r in rows) >= (0.75 if n == 3 else 0.94)


@pytest.mark.slow
@pytest.mark.parametrize("n", [10, 30])
def test_documented_sweep_unicycle(n):
    from baselines.evaluation.sizes import sweep

    rows = sweep([n], ["expert"], HELD_OUT, {"embodiment": "unicycle"}, progress=False)
    assert [r["collisions"] for r in rows] == [0] * len(rows)
    assert max(r["max_spacing_error"] for r in rows) <= 0.02


def test_contact_log_reports_contacts_and_rest_clearance():
    import io

    from baselines.evaluation.contact_log import contact_log, main

    out = io.StringIO()
    contacts, closest, clearance = contact_log(4, 9301, "clearance", {"max_cycles": 10}, "point_mass", out)
    assert clearance == pytest.approx(closest - 0.04) and contacts == out.getvalue().count(" contact bar_")
    assert "closest pair" in out.getvalue().splitlines()[-1]
    assert main(["--barrier", "thin"]) == 2
