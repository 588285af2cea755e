"""benchmarks.bench_expert runs at a tiny size and writes valid JSON (it never asserts on time)."""

import json
import subprocess
import sys

import pytest

from tests.support.hang import HANG_TIMEOUT  # noqa: E402


def test_bench_expert_writes_json(tmp_path):
    out = tmp_path / "expert.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_expert", "--quick", "--sizes", "3,5", "--steps", "3"]
    cmd += ["--backends", "numpy"]
    proc = subprocess.run(cmd + ["--out", str(out)], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert json.loads(proc.stdout[proc.stdout.index("{") :]) == result
    assert [(r["n_bars"], r["slots"], r["steps"], r["backend"]) for r in result["rows"]] == [
        (3, 2, 3, "numpy"),
        (5, 4, 3, "numpy"),
    ]
    for r in result["rows"]:
        assert r["policy_us"] > 0 and r["step_us"] > 0
        assert r["policy_over_step"] == pytest.approx(r["policy_us"] / r["step_us"])
    assert result["ratios"] == {f"numpy/n{r['n_bars']}": r["policy_over_step"] for r in result["rows"]}


@pytest.mark.parametrize(
    "bad", [["--sizes", "1"], ["--backends", "fortran"], ["--scenario", "moon"], ["--embodiment", "wheel"]]
)
def test_bench_expert_bad_arguments_are_one_line(bad):
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench_expert", *bad],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("bench_expert: error:") and "\n" not in proc.stderr.strip()


def test_bench_expert_orchard_rows(tmp_path):
    out = tmp_path / "orchard.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_expert", "--sizes", "3", "--steps", "2", "--backends", "numpy"]
    proc = subprocess.run(
        cmd + ["--scenario", "orchard_transit", "--out", str(out)], capture_output=True, text=True, timeout=HANG_TIMEOUT
    )
    assert proc.returncode == 0, proc.stderr
    [row] = json.loads(out.read_text())["rows"]
    assert (row["scenario"], row["n_bars"], row["backend"]) == ("orchard_transit", 3, "numpy")


def test_bench_expert_ab_compares_two_checkouts(tmp_path):
    """Both sides of the comparison are this checkout: the rows carry both sides' times and ratios."""
    import pathlib

    root = str(pathlib.Path(__file__).resolve().parents[2])
    cmd = [sys.executable, "-m", "benchmarks.bench_expert_ab", "--a", root, "--b", root, "--sizes", "3"]
    proc = subprocess.run(
        cmd + ["--backends", "numpy", "--rounds", "2"], capture_output=True, text=True, timeout=HANG_TIMEOUT, cwd=root
    )
    assert proc.returncode == 0, proc.stderr
    [row] = json.loads(proc.stdout.splitlines()[-1])["rows"]
    assert (row["scenario"], row["backend"], row["n_bars"]) == ("sized", "numpy", 3)
    for side in ("a", "b"):
        assert row[f"{side}_policy_us"] > 0 and row[f"{side}_step_us"] > 0
        assert row[f"{side}_policy_over_step"] == pytest.approx(row[f"{side}_policy_us"] / row[f"{side}_step_us"], 1e-2)
    assert row["median_policy_ratio_b_over_a"] > 0


def test_bench_expert_summary_ratios_and_targets():
    """``summary`` on hand-made rows: the numpy / compiled ratios and the issue's targets, met or not."""
    from benchmarks.bench_expert import summary

    def row(backend, n, policy, step):
        return {"scenario": "sized", "embodiment": "bar", "backend": backend, "n_bars": n, "policy_us": policy,
                "step_us": step, "policy_over_step": policy / step}  # fmt: skip

    rows = [row("numba", 10, 50.0, 100.0), row("numpy", 10, 400.0, 300.0), row("numba", 100, 900.0, 1500.0)]
    out = summary(rows)
    assert out["ratios"] == {"numba/n10": 0.5, "numpy/n10": 400.0 / 300.0, "numba/n100": 0.6}
    assert out["numpy_over_numba"] == {"n10": {"policy": 8.0, "step": 3.0}}
    assert [(t["value"], t["target"], t["met"]) for t in out["targets"]] == [(0.5, 1.0, True), (0.6, 0.5, False),
                                                                             (8.0, 3.0, False)]  # fmt: skip
