"""The benchmark script runs at a tiny size and writes valid JSON (it never asserts on time)."""

import json
import subprocess
import sys

import pytest


def test_bench_step_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_step", "--quick", "--sizes", "3", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert json.loads(proc.stdout[proc.stdout.index("{") :]) == result
    rows = result["rows"]
    assert {(r["topology"], r["actions"]) for r in rows} == {
        (t, a) for t in ("complete", "proximity") for a in ("random", "expert")
    }
    for r in rows:
        assert r["steps"] >= 5 and r["step_us"] > 0 and r["floor_us"] > 0
        assert r["agent_steps_per_s"] == pytest.approx(r["env_steps_per_s"] * r["n_bars"])
    assert "machine" in result and "ratios" in result


def test_bench_adapter_writes_json(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    out = tmp_path / "adapter.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_adapter", "--n-envs", "2", "--n-bars", "3"]
    cmd += ["--n-steps", "16", "--repeats", "1", "--n-workers", "0,1", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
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
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "parts.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_parts", "--quick", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    parts = result["parts"]
    assert all(value > 0 for value in parts.values())
    assert result["ratios"]["space_step_over_stepper"] == pytest.approx(
        parts["space_step_us"] / parts["physics_stepper_us"]
    )
    assert set(parts) >= {"pipe_round_trip_us", "step_signal_round_trip_us", "vec_env_start_1_workers_s"}
