"""Degradation curves (``barswarm-eval --sweep FIELD=v1,v2``): files, plots, the plain-run oracle, refusals."""

import csv
import json
import math

import pytest

from baselines.evaluate import main
from baselines.evaluation.field_sweep import PLOTTED

#: A tiny setting: 3 bars, 20-step episodes.
TINY = ("--n-bars", "3", "--env", "max_cycles=20", "--policies", "expert,idle", "--no-progress")
FIELD, VALUES = "observation_delay", (0, 2)
SEEDS = ("--seed", "7", "--episodes", "2")


def _same(a: dict, b: dict) -> bool:
    """Records equal field by field (nan equal to nan)."""
    nan = [isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k]) for k in a] if a.keys() == b.keys() else []
    return a.keys() == b.keys() and all(a[k] == b[k] or isnan for k, isnan in zip(a, nan))


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("field") / "out"
    sweep = f"{FIELD}={','.join(map(str, VALUES))}"
    assert main(["--sweep", sweep, *TINY, *SEEDS, "--out", str(out)]) == 0
    return out


def test_files_and_plots_written(swept):
    import matplotlib.image as mpimg

    data = json.loads((swept / "sweep_field.json").read_text())
    assert data["field"] == FIELD and data["values"] == list(VALUES) and data["complete"] is True
    assert len(data["episodes"]) == len(VALUES) * 2 * 2  # values x policies x seeds
    assert set(data["aggregate"]) == {f"{v}/3/{p}" for v in VALUES for p in ("expert", "idle")}
    rows = list(csv.DictReader((swept / "sweep_field.csv").open()))
    assert list(rows[0])[:4] == [FIELD, "n_bars", "policy", "seed"] and len(rows) == 8
    assert sorted({int(r[FIELD]) for r in rows}) == list(VALUES)
    table = (swept / "sweep_field.md").read_text()
    assert table.startswith(f"| {FIELD} | N | policy |") and table.count("\n") == 2 + 4
    lines = (swept / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(line)[FIELD] for line in lines] == [v for v in VALUES for _ in range(4)]
    for metric in ("collisions", "j_reduction", "time_to_aggregate"):
        img = mpimg.imread(swept / f"sweep_field_{metric}.png")
        assert img.shape[0] > 300 and img[..., :3].std() > 0.02, f"{metric} plot looks blank"
    assert set(PLOTTED) >= {"collisions", "j_reduction", "time_to_aggregate", "safety_rate"}


@pytest.mark.parametrize("value", VALUES)
def test_each_value_equals_a_plain_run(swept, tmp_path, value):
    """The oracle: ``barswarm-eval --env FIELD=v`` with the same seeds gives the same records."""
    assert main([*TINY, *SEEDS, "--env", f"{FIELD}={value}", "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())
    expected = [r for p in ("expert", "idle") for r in plain["policies"][p]["episodes"]]
    got = [
        {k: v for k, v in r.items() if k != FIELD}
        for r in json.loads((swept / "sweep_field.json").read_text())["episodes"]
        if r[FIELD] == value
    ]
    assert len(got) == len(expected) == 4
    assert all(_same(a, b) for a, b in zip(got, expected))


def test_with_sizes_equals_a_plain_size_sweep(tmp_path):
    """``--sweep F=v --sizes 3`` is ``--sizes 3 --env F=v`` (the size sweep's own records)."""
    common = ["--sizes", "3", "--env", "max_cycles=20", "--policies", "expert", "--seed", "3", "--episodes", "1"]
    assert (
        main([*common, "--sweep", "sensing_position_noise=0.0,0.05", "--no-progress", "--out", str(tmp_path / "f")])
        == 0
    )
    rows = json.loads((tmp_path / "f" / "sweep_field.json").read_text())["episodes"]
    for value in (0.0, 0.05):
        out = tmp_path / f"plain{value}"
        assert main([*common, "--env", f"sensing_position_noise={value}", "--no-progress", "--out", str(out)]) == 0
        plain = json.loads((out / "sweep.json").read_text())["episodes"]
        got = [
            {k: v for k, v in r.items() if k != "sensing_position_noise"}
            for r in rows
            if r["sensing_position_noise"] == value
        ]
        assert len(got) == len(plain) == 1 and _same(got[0], plain[0])


@pytest.mark.parametrize(
    "args, words",
    [
        (["--sweep", "no_such_field=0,1"], "not a config field"),
        (["--sweep", "observation_delay"], "expected FIELD=V1,V2"),
        (["--sweep", "observation_delay=0,-1"], "observation_delay"),
        (["--sweep", "observation_delay=0,abc"], "observation_delay"),
        (["--sweep", "observation_delay=0,,1"], "empty value"),
        (["--sweep", "observation_delay=1,1"], "repeats a value"),
        (["--sweep", "observation_delay=0,1", "--env", "observation_delay=2"], "give it once"),
        (["--sweep", "n_bars=3,4", "--n-bars", "3"], "give it once"),
        (["--sweep", "n_bars=3,4", "--sizes", "3"], "--sizes sets the number of bars"),
        (["--sweep", "observation_delay=0,1", "--sizes", "1"], "--sizes"),
        (["--sweep", "observation_delay=0,1", "--episodes", "0"], "--episodes"),
        (["--sweep", "observation_delay=0,1", "--gif"], "--gif"),
        (["--sweep", "observation_delay=0,1", "--policies", "nobody"], "unknown policy"),
    ],
)
def test_bad_sweep_refused_in_one_line(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    base = ["--env", "max_cycles=20", "--policies", "expert", "--no-progress", "--out", str(out)]
    code = main([*base, *args])  # later --policies wins over the base's
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("barswarm-eval: error:") and words in err, err
    assert not out.exists(), "nothing may be written before the options are valid"


def test_existing_out_left_alone(tmp_path, capsys):
    """A bad value does not remove an earlier sweep's files even with --overwrite."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep_field.json").write_text("{}")
    assert main(["--sweep", "observation_delay=0,-3", *TINY, "--overwrite", "--out", str(out)]) == 2
    assert (out / "sweep_field.json").read_text() == "{}"
    assert "observation_delay" in capsys.readouterr().err
