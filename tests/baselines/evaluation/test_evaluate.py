"""The scripted evaluation (main job): table, JSON, CSV, plots, GIF and CLI errors."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from barswarm_env.metrics import time_to_aggregate
from baselines.evaluate import main
from baselines.evaluation.episode import SUMMARY, wrap_crossings
from tests.support.hang import HANG_TIMEOUT  # noqa: E402


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "baselines.evaluate", *args], capture_output=True, text=True, timeout=HANG_TIMEOUT
    )


@pytest.fixture(scope="module")
def eval_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    proc = _run("--policies", "expert,idle", "--episodes", "2", "--env", "max_cycles=150", "--out", str(out), "--gif")
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_table_printed(eval_out):
    _, stdout = eval_out
    for key in SUMMARY:
        assert key in stdout
    assert "expert" in stdout and "idle" in stdout


def test_summary_json_and_csv(eval_out):
    out, _ = eval_out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env"]["max_cycles"] == 150
    expert = summary["policies"]["expert"]
    assert len(expert["episodes"]) == 2
    assert expert["aggregate"]["j_reduction"]["mean"] > 0.5
    assert summary["policies"]["idle"]["aggregate"]["j_reduction"]["mean"] == pytest.approx(0.0, abs=1e-6)
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert len(rows) == 4 and set(SUMMARY) <= set(rows[0])
    assert (out / "summary.md").read_text().startswith("| metric")


def test_plots_have_content(eval_out):
    import matplotlib.image as mpimg

    out, _ = eval_out
    for name in ("fig1_expert.png", "fig1_idle.png", "comparison.png"):
        img = mpimg.imread(out / name)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert img[..., :3].std() > 0.05, f"{name} looks blank"
    import imageio.v2 as imageio

    frames = imageio.mimread(out / "episode_expert.gif")
    assert len(frames) > 2 and not np.array_equal(frames[0], frames[-1])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policies", "expert,bogus"], "unknown policy 'bogus'"),
        (["--episodes", "0"], "--episodes=0"),
        (["--env", "n_bar=4"], "did you mean 'n_bars'"),
        (["--topology", "star"], "topology='star'"),
        (["--policies", "pretrained_mlp", "--n-bars", "5"], "pretrained_mlp"),
    ],
)
def test_cli_errors_are_one_line(args, message, capsys):
    assert main([*args, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_time_to_aggregate():
    t = 0.1 * np.arange(6)
    assert time_to_aggregate(t, [5, 3, 0.5, 2, 0.8, 0.7], 1.0) == pytest.approx(0.4)
    assert time_to_aggregate(t[:2], [0.5, 0.4], 1.0) == 0.0
    assert time_to_aggregate(t[:3], [5, 3, 2], 1.0) == float("inf")


def test_wrap_crossings():
    theta = np.array([[1.5, 0.0], [1.56, 0.0], [-1.56, 0.0], [-1.5, 0.1]])
    assert wrap_crossings(theta).tolist() == [False, True, False]
