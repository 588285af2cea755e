"""benchmarks/bench_main_job.py: its JSON (two checkouts, interleaved runs) and its one-line errors.

Runs a tiny evaluation instead of the main job (``--args``): what is checked is the script's
bookkeeping, never a time.
"""

import json
import subprocess
import sys
from pathlib import Path

from tests.support.hang import HANG_TIMEOUT

ROOT = Path(__file__).resolve().parents[2]
TINY = "--policies idle --episodes 1 --env max_cycles=5"


def _bench(*args):
    cmd = [sys.executable, "-m", "benchmarks.bench_main_job", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT, cwd=ROOT)


def test_bench_main_job_writes_json_of_both_checkouts(tmp_path):
    out = tmp_path / "main_job.json"
    proc = _bench("--a", ".", "--b", ".", "--rounds", "2", "--args", TINY, "--b-args", "--workers 1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["rounds"] == 2
    assert data["a"]["args"] == TINY.split() and data["b"]["args"] == [*TINY.split(), "--workers", "1"]
    for side in ("a", "b"):
        runs = data[side]["runs"]
        assert len(runs) == 2 and all(r["wall_s"] > 0 and r["cpu_s"] > 0 for r in runs)
        assert data[side]["fastest_wall_s"] == min(r["wall_s"] for r in runs)
        assert data[side]["checkout"] == str(ROOT)
    ratios = [b["wall_s"] / a["wall_s"] for a, b in zip(data["a"]["runs"], data["b"]["runs"])]
    assert abs(data["ratios"]["b_over_a_wall"] - sum(ratios) / 2) < 1e-12  # the median of two is their mean
    assert "main job b / a: wall" in proc.stdout


def test_bench_main_job_errors_are_one_line(tmp_path):
    bad = _bench("--a", str(tmp_path), "--b", ".")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "not a barswarm checkout" in bad.stderr
    failing = _bench("--a", ".", "--b", ".", "--rounds", "1", "--args", "--episodes 0")
    assert failing.returncode == 2 and failing.stderr.count("\n") == 1, failing.stderr
    assert "the main job failed" in failing.stderr and "--episodes=0 is invalid" in failing.stderr
