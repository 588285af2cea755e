"""``benchmarks.bench_orchard_ab``: its arguments are checked before any worker starts, and one round of one case
times a plain and an orchard worker per checkout (no timing is asserted)."""

import json

import pytest

from benchmarks import bench_orchard_ab


def test_bad_arguments_are_one_line_errors(capsys, tmp_path):
    assert bench_orchard_ab.parse_cases(None) == bench_orchard_ab.CASES
    assert bench_orchard_ab.parse_cases("proximity/100, complete/10") == [("proximity", 100), ("complete", 10)]
    for bad in ("complete/11", "", "ring/10"):
        with pytest.raises(ValueError, match="--cases"):
            bench_orchard_ab.parse_cases(bad)
    assert bench_orchard_ab.main(["--cases", "ring/10"]) == 2
    assert bench_orchard_ab.main(["--checkouts", str(tmp_path)]) == 2  # no barswarm_env there
    assert bench_orchard_ab.main(["--rounds", "0"]) == 2
    assert bench_orchard_ab.main(["--api", "aec"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4 and all(line.startswith("bench_orchard_ab: error: ") for line in err)
    assert "'ring/10'" in err[0] and str(tmp_path) in err[1] and "--rounds 0" in err[2] and "array, dict" in err[3]


def test_one_round_times_a_plain_and_an_orchard_worker_per_checkout(capsys):
    args = ["--checkouts", ".,.", "--rounds", "1", "--cases", "complete/10"]
    assert bench_orchard_ab.main(args) == 0
    out = json.loads(capsys.readouterr().out.splitlines()[-1])
    (row,) = out["rows"]
    assert (row["topology"], row["n_bars"], row["api"]) == ("complete", 10, "array")
    first, second = row["checkouts"]
    for entry in (first, second):
        assert entry["orchard_us"] > 0 and entry["plain_us"] > 0 and entry["median_orchard_over_plain"] > 0
    assert "median_orchard_over_first" not in first and second["median_orchard_over_first"] > 0
