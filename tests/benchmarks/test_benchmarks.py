"""The benchmark script runs at a tiny size and writes valid JSON (it never asserts on time)."""

import importlib.util
import json
import subprocess
import sys
import threading
import time

import pytest

from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from tests.support.optional import require


def test_bench_step_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_step", "--quick", "--sizes", "3", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert json.loads(proc.stdout[proc.stdout.index("{") :]) == result
    rows = [r for r in result["rows"] if r["scenario"] == "random"]
    assert {(r["topology"], r["actions"]) for r in rows} == {
        (t, a) for t in ("complete", "proximity") for a in ("random", "expert")
    }
    orchard = [r for r in result["rows"] if r["scenario"] == "orchard_aggregate"]
    assert {(r["n_bars"], r["topology"], r["trunks"]) for r in orchard} == {(3, "complete", 220), (3, "proximity", 220)}
    for r in orchard:  # over the plain row measured in the same rounds (carried by the orchard row)
        key = f"orchard_n3_{r['topology']}_random_step_over_plain"
        assert r["plain_step_us"] > 0 and r["plain_floor_us"] > 0
        assert result["ratios"][key] == pytest.approx(r["step_us"] / r["plain_step_us"])
        # --quick replays one round: its median of per-round ratios is that round's ratio
        assert result["ratios"][f"{key}_median"] == r["step_over_plain_median"] == pytest.approx(result["ratios"][key])
    for r in result["rows"]:
        assert r["steps"] >= 5 and r["step_us"] > 0 and r["floor_us"] > 0 and r["step_array_us"] > 0
        assert r["advance_floor_us"] > 0  # the floor without its state read (the floor's definition before)
        assert r["agent_steps_per_s"] == pytest.approx(r["env_steps_per_s"] * r["n_bars"])
        assert r["dict_over_array"] == pytest.approx(r["step_us"] / r["step_array_us"])
        assert r["rounds"] == 1 and r["step_over_floor_median"] == pytest.approx(r["step_over_floor"])
    for topology in ("complete", "proximity"):  # the dict API's cost over step_array, plain random rows
        plain = next(r for r in rows if (r["topology"], r["actions"]) == (topology, "random"))
        assert result["ratios"][f"n3_{topology}_dict_over_array_step"] == plain["dict_over_array"]
    assert "machine" in result and "ratios" in result
    # the numpy path's row beside the compiled one, the expert's rows, and issue 25's targets with their bounds
    from barswarm_env import kernels

    if kernels.AVAILABLE:  # the row, and the ratio from the two backends' interleaved processes (bench_step_ab's)
        assert any(r["backend"] == "numpy" for r in result["rows"])
        (pair,) = result["numpy_over_compiled"]
        assert (pair["n_bars"], pair["topology"]) == (3, "complete") and pair["numpy_us"] > 0 < pair["compiled_us"]
        ratio = result["ratios"]["n3_complete_numpy_over_compiled_step"]
        assert ratio == pair["median_ratio_numpy_over_compiled"] > 0
    (expert,) = result["expert_rows"]
    assert expert["n_bars"] == 3 and result["ratios"]["expert_over_step_n3_complete"] == expert["policy_over_step"]
    targets = {t["key"]: t for t in result["targets"]}
    assert set(targets) == {f"orchard_n3_{t}_random_step_over_plain" for t in ("complete", "proximity")}
    for t in targets.values():
        assert t["target"] == 1.3 and t["met"] == (t["value"] <= 1.3)
    if importlib.util.find_spec("mpe2") is not None:  # the reference that pip install -e ".[bench]" brings
        mpe = result["mpe2_simple_spread"]
        assert "error" not in mpe and mpe["agent_steps_per_s"] > 0, mpe
        assert f"mpe2 {mpe['env']} N=10 continuous:" in proc.stdout


def test_bench_adapter_writes_json(tmp_path):
    require("stable_baselines3")
    require("supersuit")
    out = tmp_path / "adapter.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_adapter", "--n-envs", "2", "--n-bars", "3"]
    cmd += ["--n-steps", "16", "--repeats", "1", "--n-workers", "0,1", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    rows = {r["route"]: r for r in result["rows"]}
    assert set(rows) == {
        *("native, 0 workers", "native, 1 workers", "supersuit, num_cpus=0"),
        *("physics only (reference)", "no env (reference)"),
    }
    assert {r["slots"] for r in rows.values()} == {6}
    assert rows["native, 1 workers"]["processes"] == 2
    supersuit = rows["supersuit, num_cpus=0"]["agent_steps_per_s"]
    for r in rows.values():
        assert r["over_best_supersuit"] == pytest.approx(r["agent_steps_per_s"] / supersuit)
    assert result["physics_only_over_supersuit"] == rows["physics only (reference)"]["over_best_supersuit"]
    native = [r["over_best_supersuit"] for name, r in rows.items() if name.startswith("native")]
    assert result["native_over_supersuit"] == max(native)
    assert result["in_process_native_over_supersuit"] == rows["native, 0 workers"]["over_best_supersuit"]


def test_bench_parts_writes_json(tmp_path):
    require("stable_baselines3")
    out = tmp_path / "parts.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_parts", "--quick", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    parts = result["parts"]
    assert all(value > 0 for value in parts.values())
    assert result["ratios"]["space_step_over_stepper"] == pytest.approx(
        parts["space_step_us"] / parts["physics_stepper_us"]
    )
    assert set(parts) >= {"pipe_round_trip_us", "step_signal_round_trip_us", "vec_env_start_1_workers_s"}


def test_signalled_worker_reads_a_pending_wake_up_without_counting_a_round():
    # A worker woken from its sleep on the pipe takes the step at once and leaves the wake-up unread; its
    # next wait_go returns False for it. Counting that as a round made bench_parts' worker exit one step early
    # ("the worker process ForkServerProcess-3 died (exit code 0)" under load). Run in a thread, in order:
    from benchmarks.bench_parts import _signalled
    from training.sb3.copy_group import ASLEEP, DONE, StepSignal, worker_context

    ctx = worker_context()
    step_signal = StepSignal(ctx)
    here, there = ctx.Pipe()
    here.send("wake")  # the unread wake-up of an earlier step
    worker = threading.Thread(target=_signalled, args=(step_signal, there, 1), daemon=True)
    worker.start()
    hang = time.monotonic() + HANG_TIMEOUT  # only against a hang: the loop waits for a state, not for a time
    while worker.is_alive() and not step_signal.values[ASLEEP] and time.monotonic() < hang:
        time.sleep(0.001)
    # the worker read the wake-up, found no step and fell asleep waiting for one (it falls asleep only
    # once the pipe is empty: wait_go polls the pipe before it sleeps)
    assert worker.is_alive() and step_signal.values[ASLEEP] == 1 and step_signal.values[DONE] == 0
    assert not there.poll()
    step_signal.post(1, here)  # sees ASLEEP and sends a wake-up
    worker.join(timeout=HANG_TIMEOUT)
    assert not worker.is_alive() and step_signal.values[DONE] == 1


# ------------------------------------------------------------------ mpe2 reference
def test_mpe2_reference_is_the_newest_simple_spread_installed():
    require("mpe2")
    from benchmarks.bench_step import SIMPLE_SPREAD_VERSIONS, bench_mpe2

    newest = next(name for name in SIMPLE_SPREAD_VERSIONS if importlib.util.find_spec(f"mpe2.{name}"))
    result = bench_mpe2(n=3, steps=5)
    assert "error" not in result, result
    assert result["env"] == newest and result["n_agents"] == 3 and result["agent_steps_per_s"] > 0


def test_mpe2_before_1_2_is_read_under_its_old_name(monkeypatch):
    mpe2 = require("mpe2")
    from benchmarks.bench_step import bench_mpe2

    current = importlib.import_module("mpe2.simple_spread_v4")
    monkeypatch.setitem(sys.modules, "mpe2.simple_spread_v4", None)  # as if absent: import raises ImportError
    monkeypatch.setitem(sys.modules, "mpe2.simple_spread_v3", current)  # the name of mpe2 < 1.2
    monkeypatch.setattr(mpe2, "simple_spread_v3", current, raising=False)
    result = bench_mpe2(n=3, steps=5)
    assert result["env"] == "simple_spread_v3" and result["agent_steps_per_s"] > 0


def test_missing_mpe2_reference_is_an_error_in_the_json_and_on_screen(monkeypatch, capsys, tmp_path):
    from benchmarks import bench_step

    for name in bench_step.SIMPLE_SPREAD_VERSIONS:
        monkeypatch.setitem(sys.modules, f"mpe2.{name}", None)
    out = tmp_path / "bench.json"
    argv = ["--quick", "--sizes", "10", "--embodiments", "bar", "--out", str(out)]
    assert bench_step.main(argv) == 0  # barswarm's own rows are still measured
    result = json.loads(out.read_text())
    error = result["mpe2_simple_spread"]["error"]
    assert "mpe2.simple_spread_v4" in error and "mpe2.simple_spread_v3" in error and "[bench]" in error
    assert set(result["mpe2_simple_spread"]) == {"error"}
    assert "n10_agent_steps_over_mpe2" not in result["ratios"] and "n10_complete_step_over_floor" in result["ratios"]
    assert "n10_complete_step_over_floor_median" in result["ratios"]
    assert f"mpe2 reference: error: {error}" in capsys.readouterr().out.splitlines()


def test_bench_orchard_writes_json(tmp_path):
    out = tmp_path / "orchard.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_orchard", "--sizes", "3", "--topologies", "complete"]
    cmd += ["--steps", "5", "--repeats", "1", "--rows", "3", "--trees", "4", "--out", str(out)]
    subprocess.run(cmd, check=True)
    rows = json.loads(out.read_text())["rows"]
    assert [(r["n"], r["topology"], r["trunks"]) for r in rows] == [(3, "complete", 12)]
    assert rows[0]["ratio"] > 0


def test_bench_step_parts_writes_json():
    cmd = [sys.executable, "-m", "benchmarks.bench_step_parts", "--n", "3", "--reps", "60"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)["rows"]
    assert [(r["topology"], r["n_bars"]) for r in rows] == [("complete", 3), ("proximity", 3)]
    assert all(v > 0 for r in rows for k, v in r.items() if k not in ("topology", "n_bars"))
    bad = subprocess.run(cmd[:3] + ["--n", "1"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert bad.returncode == 2 and bad.stderr.startswith("bench_step_parts: error:")


def test_bench_filter_writes_json(tmp_path):
    out = tmp_path / "filter.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_filter", "--sizes", "3", "--steps", "3", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert json.loads(proc.stdout[proc.stdout.index("{") :]) == result
    assert {r["policy"] for r in result["rows"]} == {"expert", "random", "charge"}
    for r in result["rows"]:
        assert r["filter_us"] > 0 and r["step_us"] > 0
        assert result["ratios"][f"3/{r['policy']}"] == pytest.approx(r["filter_us"] / r["step_us"])


def test_step_calls_writes_json_and_refuses_bad_arguments():
    cmd = [sys.executable, "-m", "benchmarks.step_calls", "--n", "3", "--reps", "5"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["n_bars"] == 3 and result["topology"] == "complete"
    assert result["by_function"]["env.py:step_array"] == 1.0  # one call per profiled step
    assert result["calls_per_step"] == pytest.approx(sum(result["by_function"].values()), abs=0.05)
    bad = subprocess.run(cmd[:3] + ["--topology", "ring"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert bad.returncode == 2 and bad.stderr.startswith("step_calls: error:") and "'ring'" in bad.stderr
    orchard = subprocess.run(cmd + ["--scenario", "orchard"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert orchard.returncode == 0, orchard.stderr
    counted = json.loads(orchard.stdout)
    assert counted["scenario"] == "orchard" and counted["by_function"]["scenario.py:update"] == 1.0
    bad = subprocess.run(cmd + ["--scenario", "forest"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert bad.returncode == 2 and bad.stderr.startswith("step_calls: error:") and "'forest'" in bad.stderr
    dicts = subprocess.run(cmd + ["--api", "dict"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert dicts.returncode == 0, dicts.stderr
    counted = json.loads(dicts.stdout)
    assert counted["api"] == "dict" and counted["by_function"]["env.py:step"] == 1.0
    calls = counted["by_function"]
    assert calls["actions.py:stack_actions"] == 1.0 and "env.py:step_array" not in calls
    bad = subprocess.run(cmd + ["--api", "aec"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert bad.returncode == 2 and bad.stderr.startswith("step_calls: error:") and "'aec'" in bad.stderr


def test_bench_step_ab_cases_are_checked(capsys):
    from benchmarks import bench_step_ab

    assert bench_step_ab.parse_cases(None) == bench_step_ab.CASES
    assert bench_step_ab.parse_cases("bar/complete/10, unicycle/proximity/100") == [
        ("bar", "complete", 10), ("unicycle", "proximity", 100)
    ]  # fmt: skip
    for bad in ("bar/complete/11", "", "bar/ring/10"):
        with pytest.raises(ValueError, match="--cases"):
            bench_step_ab.parse_cases(bad)
    assert bench_step_ab.main(["--a", ".", "--b", ".", "--cases", "bar/ring/10"]) == 2
    assert bench_step_ab.main(["--a", ".", "--b", ".", "--backend", "gpu"]) == 2
    assert bench_step_ab.main(["--a", ".", "--b", ".", "--scenario", "forest"]) == 2
    assert bench_step_ab.main(["--a", ".", "--b", ".", "--scenario", "orchard", "--cases", "unicycle/complete/10"]) == 2
    assert bench_step_ab.main(["--a", ".", "--b", ".", "--api", "aec"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("bench_step_ab: error: --cases 'bar/ring/10'") and "--backend 'gpu'" in err[1]
    assert "--scenario 'forest'" in err[2] and "the orchard rows are bars'" in err[3]
    assert "--api 'aec'" in err[4] and "array, dict" in err[4]


def test_bench_step_ab_dict_api_runs_env_step(capsys):
    # one round of one case on this checkout against itself: the rows name the API and time both workers
    from benchmarks import bench_step_ab

    args = ["--a", ".", "--b", ".", "--rounds", "1", "--cases", "bar/complete/10", "--api", "dict"]
    assert bench_step_ab.main(args) == 0
    out = json.loads(capsys.readouterr().out.splitlines()[-1])
    (row,) = out["rows"]
    assert out["api"] == row["api"] == "dict" and row["a_us"] > 0 and row["b_us"] > 0
