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
    cmd = [sys.executable, "-m", "benchmarks.bench_adapter", "--n-envs", "1", "--n-bars", "3"]
    cmd += ["--n-steps", "16", "--repeats", "1", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert result["native"]["slots"] == result["supersuit"]["slots"] == 3
    assert result["native_over_supersuit"] == pytest.approx(
        result["native"]["agent_steps_per_s"] / result["supersuit"]["agent_steps_per_s"]
    )
