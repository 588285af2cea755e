"""``--sizes`` on ``barswarm-eval`` and ``training.compare`` (issue 26 items 8-11): checked up front, one rule for both.

Every option is validated before ``--out`` is touched (a complete sweep survives a bad
``--overwrite`` run), ``--scenario`` / ``--env scenario=...`` are honoured (sized orchards),
repeated or empty sizes are refused, and a size too large for the machine is one line.
"""

import json

import pytest

from baselines.evaluate import main as eval_main
from training.compare import main as compare_main

TINY = ["--episodes", "1", "--env", "max_cycles=5", "--no-progress"]
TOOLS = {"eval": (eval_main, ["--policies", "idle"]), "compare": (compare_main, ["--baselines", "idle"])}


def _run(tool, *args):
    main, policies = TOOLS[tool]
    return main([*policies, *TINY, *args])


def _one_line(capsys, needle):
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err and needle in err, err
    return err


@pytest.mark.parametrize("tool", sorted(TOOLS))
@pytest.mark.parametrize(
    "bad, needle",
    [
        (["--seed", "-5"], "--seed=-5 is invalid"),
        (["--episodes", "0"], "--episodes=0 is invalid"),
        (["--env", "barrier=thin"], "barrier='thin' is invalid"),
    ],
)
def test_a_bad_option_with_overwrite_keeps_the_complete_sweep(tool, bad, needle, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert _run(tool, "--sizes", "3", "--out", str(out)) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert json.loads(before["sweep.json"])["complete"] is True
    capsys.readouterr()
    assert _run(tool, "--sizes", "3", "--overwrite", "--out", str(out), *bad) == 2
    _one_line(capsys, needle)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("tool", sorted(TOOLS))
@pytest.mark.parametrize("how", [["--scenario", "orchard_transit"], ["--env", "scenario=orchard_transit"]])
def test_sizes_sweep_the_scenario_asked_for(tool, how, tmp_path):
    out = tmp_path / "sweep"
    assert _run(tool, "--sizes", "3,4", "--out", str(out), *how) == 0
    data = json.loads((out / "sweep.json").read_text())
    assert {n: env["scenario"] for n, env in data["env"].items()} == {"3": "orchard_transit", "4": "orchard_transit"}
    assert data["env"]["4"]["observed_neighbors"] == 3 and data["env"]["4"]["barrier"] == "clearance"
    assert data["env"]["4"]["spawn_size"] == 6.0  # the orchard keeps its spawn region (the config's default)
    assert {r["n_bars"] for r in data["episodes"]} == {3, 4}


@pytest.mark.parametrize("tool", sorted(TOOLS))
@pytest.mark.parametrize("sizes, needle", [("3,3", "size 3 is given more than once"), ("3,,10", "'3,,10' is invalid")])
def test_repeated_or_empty_sizes_are_refused(tool, sizes, needle, tmp_path, capsys):
    assert _run(tool, "--sizes", sizes, "--out", str(tmp_path / "o")) == 2
    _one_line(capsys, needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("tool", sorted(TOOLS))
@pytest.mark.parametrize(
    "size, needle",
    [
        ("10000000", "n_bars=10000000 with topology='complete' is too large for this machine"),
        # so large that its sized spawn square is refused first (float64 no longer resolves it)
        ("99999999999999999999", "spawn_size="),
    ],
)
def test_a_size_too_large_for_the_machine_is_one_line(tool, size, needle, tmp_path, capsys):
    assert _run(tool, "--sizes", f"3,{size}", "--out", str(tmp_path / "o")) == 2
    _one_line(capsys, needle)
    assert not (tmp_path / "o").exists()  # refused before anything is written


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_n_bars_in_env_overrides_is_refused_with_sizes(tool, tmp_path, capsys):
    assert _run(tool, "--sizes", "3", "--env", "n_bars=5", "--out", str(tmp_path / "o")) == 2
    _one_line(capsys, "--sizes")
