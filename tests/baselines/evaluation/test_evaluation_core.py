"""The evaluation core (baselines.evaluation): statistic against scipy, writers round-trip, rollout, --sizes.

Oracles: scipy.stats (Student t quantiles and intervals) and numpy on hand-built
records; ``baselines.evaluation.episode.run_episode`` called directly for the rollout.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.stats as stats  # the outside oracle for the statistic (dev extra)

from barswarm_env import make_config
from baselines.evaluation import aggregate, evaluate, mean_ci, named_entry
from baselines.evaluation.aggregate import t_quantile_975
from baselines.evaluation.metrics import KEYS, METRICS, metric_keys
from baselines.evaluation.writers import format_stat, read_csv, read_json, size_table, write_csv, write_json
from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from tests.support.optional import require


# ------------------------------------------------------------------ statistic
def test_t_quantile_matches_scipy():
    for df in range(1, 400):
        assert t_quantile_975(df) == pytest.approx(stats.t.ppf(0.975, df), abs=6e-4), df
    assert math.isnan(t_quantile_975(0))


@pytest.mark.parametrize("n", [2, 3, 5, 20, 31, 100])
def test_mean_ci_matches_scipy_and_numpy(n):
    rng = np.random.default_rng(n)
    v = rng.normal(3.0, 2.0, n)
    s = mean_ci(v)
    low, high = stats.t.interval(0.95, n - 1, loc=v.mean(), scale=stats.sem(v))
    assert s["mean"] == pytest.approx(v.mean(), rel=1e-12)
    # the quantile table has 3 decimals: compare the half-widths (relative error <= 3e-4)
    assert s["mean"] - s["ci_low"] == pytest.approx(v.mean() - low, rel=1e-3)
    assert s["ci_high"] - s["mean"] == pytest.approx(high - v.mean(), rel=1e-3)
    assert (s["min"], s["max"], s["n"], s["episodes"]) == (v.min(), v.max(), n, n)


def test_mean_ci_counts_non_finite_values_without_averaging_them():
    s = mean_ci([1.0, float("inf"), 3.0, float("nan")])
    _, high = stats.t.interval(0.95, 1, loc=2.0, scale=stats.sem([1.0, 3.0]))
    assert (s["mean"], s["n"], s["episodes"], s["min"], s["max"]) == (2.0, 2, 4, 1.0, 3.0)
    assert s["ci_high"] - 2.0 == pytest.approx(high - 2.0, rel=1e-3) == 2.0 - s["ci_low"]
    one, none, same = mean_ci([5.0]), mean_ci([math.inf]), mean_ci([0.0, 0.0, 0.0])
    assert one["mean"] == 5.0 and math.isnan(one["ci_low"]) and one["n"] == 1
    assert math.isnan(none["mean"]) and none["n"] == 0 and none["episodes"] == 1
    assert (same["ci_low"], same["ci_high"]) == (0.0, 0.0)


def _rows():
    rng = np.random.default_rng(7)
    rows = []
    for n_bars in (3, 10):
        for policy in ("b", "a"):
            for seed in range(5):
                rows.append(
                    {
                        "n_bars": n_bars,
                        "policy": policy,
                        "seed": seed,
                        "j_reduction": float(rng.uniform()),
                        "time_to_aggregate": float(rng.uniform(1, 9)) if seed % 2 else math.inf,
                        "collisions": float(rng.integers(0, 4)),
                        "my_metric": float(rng.normal()),
                    }
                )
    return rows


def test_aggregate_groups_rows_and_matches_numpy():
    rows = _rows()
    agg = aggregate(rows, ("n_bars", "policy"))
    assert list(agg) == [(3, "b"), (3, "a"), (10, "b"), (10, "a")]  # first-seen order
    for (n, p), by_metric in agg.items():
        members = [r for r in rows if r["n_bars"] == n and r["policy"] == p]
        for key, s in by_metric.items():
            v = np.array([r[key] for r in members])
            f = v[np.isfinite(v)]
            assert s["mean"] == pytest.approx(f.mean()) and s["n"] == len(f) and s["episodes"] == 5
            half = stats.t.ppf(0.975, len(f) - 1) * f.std(ddof=1) / np.sqrt(len(f))
            assert s["ci_high"] - s["mean"] == pytest.approx(half, rel=1e-3)
    # the listed metrics first, in METRICS order, then the unlisted one
    assert metric_keys(rows) == ("j_reduction", "collisions", "time_to_aggregate", "my_metric")
    assert list(METRICS).index("collisions") < list(METRICS).index("time_to_aggregate")


def test_format_stat_says_how_many_values_were_finite():
    assert format_stat(mean_ci([1.0, 2.0, 3.0])) == "2 [-0.484, 4.48]"
    assert format_stat(mean_ci([1.0, math.inf])) == "1 (n=1)"
    assert format_stat(mean_ci([math.inf, math.inf])) == "nan (n=0)"


# -------------------------------------------------------------------- writers
def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], float) and math.isnan(a[k]):
            assert math.isnan(b[k]), k
        else:
            assert a[k] == b[k] and type(a[k]) is type(b[k]), (k, a[k], b[k])


def test_csv_and_json_round_trip(tmp_path):
    rows = _rows()
    rows[0]["my_metric"] = math.nan
    rows[1]["j_reduction"] = 1 / 3  # every digit survives
    back = read_csv(write_csv(tmp_path / "r.csv", rows))
    assert len(back) == len(rows)
    for a, b in zip(rows, back):
        _same(a, b)
    data = {"episodes": rows, "aggregate": {f"{n}/{p}": v for (n, p), v in aggregate(rows, KEYS[:2]).items()}}
    loaded = read_json(write_json(tmp_path / "r.json", data))
    for a, b in zip(rows, loaded["episodes"]):
        _same(a, b)
    for key, by_metric in data["aggregate"].items():
        for metric, s in by_metric.items():
            _same(s, loaded["aggregate"][key][metric])


def test_size_table_has_a_row_per_size_and_policy_and_marks_skipped_ones():
    rows = _rows()
    skipped = [{"n_bars": 3, "policy": "model", "reason": "it does not fit"}]
    lines = size_table(rows, skipped, policies=["model", "a", "b"]).splitlines()
    assert lines[0] == "| N | policy | episodes | j_reduction | collisions | time_to_aggregate | my_metric |"
    assert [line.split(" | ")[:2] for line in lines[2:7]] == [["| 3", "model"], ["| 3", "a"], ["| 3", "b"]] + [
        ["| 10", "a"],
        ["| 10", "b"],
    ]
    assert lines[2] == "| 3 | model | 0 (not run) | - | - | - | - |" and "(n=2)" in lines[3]
    assert lines[7:] == ["", "- not run: N = 3, model: it does not fit"]
    assert len(size_table(rows).splitlines()) == 2 + 4  # nothing skipped: the table alone


# -------------------------------------------------------------------- rollout
def test_rollout_records_are_run_episode_summaries_on_the_same_seeds():
    from barswarm_env import barswarm_v0
    from baselines.evaluation.episode import run_episode
    from baselines.policies import make_policy

    config = make_config(scenario="paper_simulation", n_bars=4, max_cycles=12)
    episodes = evaluate([(config, [named_entry("expert"), named_entry("random")])], [5, 6])
    assert [(e.row["policy"], e.row["seed"], e.row["n_bars"]) for e in episodes] == [
        ("expert", 5, 4),
        ("expert", 6, 4),
        ("random", 5, 4),
        ("random", 6, 4),
    ]
    for e in episodes:
        env = barswarm_v0.parallel_env(config=config)
        direct = run_episode(env, make_policy(e.row["policy"], env, e.row["seed"]), e.row["seed"]).summary
        assert {k: e.row[k] for k in direct} == pytest.approx(direct)
        assert e.row["aggregated"] == float(math.isfinite(direct["time_to_aggregate"]))
        assert e.record.series["lyapunov"].shape == (13,)


# ----------------------------------------------------------- compare --sizes
def _compare(*args):
    cmd = [sys.executable, "-m", "training.compare", "--episodes", "2", "--env", "max_cycles=15", "--no-progress"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=HANG_TIMEOUT)


def test_compare_sizes_writes_one_table_and_a_plot_per_metric(tmp_path):
    out = tmp_path / "sizes"
    proc = _compare("--sizes", "3,4", "--baselines", "expert,idle", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "sweep.json").read_text())
    assert data["sizes"] == [3, 4] and data["policies"] == ["expert", "idle"] and data["seeds"] == [1000, 1001]
    assert data["env"]["4"]["observed_neighbors"] == 3 and data["env"]["4"]["barrier"] == "clearance"
    assert data["env"]["3"]["max_cycles"] == 15 and data["skipped"] == []
    assert [(r["n_bars"], r["policy"], r["seed"]) for r in data["episodes"]] == [
        (n, p, s) for n in (3, 4) for p in ("expert", "idle") for s in (1000, 1001)
    ]
    table = (out / "sweep.md").read_text().splitlines()
    assert len(table) == 2 + 2 * 2 and table[0].startswith("| N | policy | episodes | j_reduction")
    for metric in metric_keys(data["episodes"]):
        assert (out / f"sweep_{metric}.png").stat().st_size > 0, metric
    assert len(read_csv(out / "sweep.csv")) == 8 and len((out / "episodes.jsonl").read_text().splitlines()) == 8


def test_compare_sizes_skips_a_model_where_its_layout_does_not_fit(tmp_path):
    """The shipped MLP has 9 neighbour slots: it runs at N = 10 only, with a row that says why not at N = 3."""
    require("stable_baselines3")
    from training import PRETRAINED_MLP_DIR

    out = tmp_path / "sizes"
    model = ["--models", str(PRETRAINED_MLP_DIR), "--names", "mlp"]
    proc = _compare("--sizes", "3,10", *model, "--baselines", "idle", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "mlp not run at N = 3: " in proc.stdout and "expects observations of size" in proc.stdout
    data = json.loads((out / "sweep.json").read_text())
    assert [(s["n_bars"], s["policy"]) for s in data["skipped"]] == [(3, "mlp")]
    assert {(r["n_bars"], r["policy"]) for r in data["episodes"]} == {(3, "idle"), (10, "mlp"), (10, "idle")}
    table = (out / "sweep.md").read_text().splitlines()
    assert [line.split(" | ")[1] for line in table[2:6]] == ["mlp", "idle", "mlp", "idle"]  # entry order at each N
    assert table[2].startswith("| 3 | mlp | 0 (not run) |") and "- not run: N = 3, mlp: model" in table[-1]
    none = _compare("--sizes", "3,4", *model, "--out", str(tmp_path / "no"))
    err = none.stderr.strip()
    assert none.returncode == 2 and "fits none of the sizes 3,4" in err and "\n" not in err
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--sizes", "3,x"], "--sizes '3,x' is invalid"),
        (["--sizes", "3,3"], "size 3 is given more than once"),
        (["--sizes", "3", "--env", "barrier=thin"], "barrier='thin' is invalid"),
    ],
)
def test_compare_sizes_errors_are_one_line(args, message, tmp_path, capsys):
    from training.compare import main

    assert main([*args, "--baselines", "idle", "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("training.compare: error:") and message in err and "\n" not in err


@pytest.mark.parametrize("tool", ["eval", "compare"])
def test_a_failing_episode_of_a_sweep_keeps_the_finished_ones(tool, tmp_path, monkeypatch, capsys):
    import baselines.evaluate as evaluate_cli
    import baselines.evaluation.rollout as core
    import training.compare as compare_cli

    real, calls = core.run_episode, []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise FloatingPointError("injected failure")
        return real(*args, **kwargs)

    monkeypatch.setattr(core, "run_episode", flaky)
    out = tmp_path / "sweep"
    policies = ["--policies", "idle"] if tool == "eval" else ["--baselines", "idle"]
    argv = ["--sizes", "3", *policies, "--episodes", "4", "--env", "max_cycles=5", "--out", str(out), "--no-progress"]
    assert (evaluate_cli if tool == "eval" else compare_cli).main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "injected failure" in err
    data = json.loads((out / "sweep.json").read_text())
    assert data["complete"] is False and "injected failure" in data["error"]
    assert [r["seed"] for r in data["episodes"]] == [1000, 1001]
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 2
