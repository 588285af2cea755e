"""Run directories written before the trainer refactor still resume and load; a newer format is refused clearly.

``tests/fixtures/sb3_run_format1`` is a run written by the trainer as it was before
``training.core.run_plan`` existed (commit 6074225), with the command recorded in its
``config.json`` (``--net-arch 8 8 --total-timesteps 96 --checkpoint-freq 48``, 3 bars,
16-step episodes); only its last checkpoint (96 timesteps) and the record are kept. ``tests/fixtures/rllib_run_format1``
is an RLlib run of the same commit (one iteration, ``--hiddens 8 8``; its command is in its
``config.json``), 236 KB.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")

from barswarm_env import barswarm_v0, make_config  # noqa: E402
from tests.support.hang import HANG_TIMEOUT, run_module  # noqa: E402
from training import load_policy  # noqa: E402

FIXTURES = pathlib.Path(__file__).resolve().parents[1] / "fixtures"
FIXTURE = FIXTURES / "sb3_run_format1"


def _train(*args):
    return run_module("training.train", *args)


@pytest.fixture
def old_run(tmp_path):
    run = tmp_path / "run"
    shutil.copytree(FIXTURE, run)
    return run


def test_a_run_of_the_old_trainer_resumes(old_run):
    before = json.loads((old_run / "config.json").read_text())
    proc = _train("--resume", "--out", str(old_run), "--total-timesteps", "144")
    assert proc.returncode == 0, proc.stderr[-2000:]
    cfg = json.loads((old_run / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["timesteps"] == 144
    assert [s["resumed"] for s in cfg["segments"]] == [False, True]
    assert cfg["args"] == {**before["args"], "total_timesteps": 144}  # every other setting from the old record
    first, second = cfg["training_seeds"]["rollouts"]
    assert first == before["training_seeds"]["rollouts"][0] and second[0] > first[1]  # fresh episodes
    assert (old_run / "model.zip").is_file()


def test_a_checkpoint_of_the_old_trainer_loads_and_acts(old_run):
    cfg = json.loads((old_run / "config.json").read_text())
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    obs, _ = env.reset(seed=3)
    policy = load_policy(old_run / "checkpoints" / "model_96_steps.zip", env=env)
    actions = policy(obs)
    values = np.stack([actions[a] for a in env.possible_agents]) if isinstance(actions, dict) else actions
    assert np.isfinite(values).all() and np.abs(values).max() <= 1.0


def test_a_run_of_a_newer_format_is_refused_with_the_reason(old_run):
    cfg = json.loads((old_run / "config.json").read_text())
    (old_run / "config.json").write_text(json.dumps({**cfg, "format": 2}))
    proc = _train("--resume", "--out", str(old_run), "--total-timesteps", "144")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "run format 2" in lines[0] and "reads formats 1..1" in lines[0], proc.stderr


def test_an_rllib_run_of_the_old_trainer_resumes_and_its_checkpoint_loads(tmp_path):
    require("ray")
    import csv

    run = tmp_path / "rllib"
    shutil.copytree(FIXTURES / "rllib_run_format1", run)
    argv = [sys.executable, "-m", "training.rllib_train", "--resume", "--out", str(run), "--iterations", "2"]
    proc = subprocess.run([*argv, "--num-cpus", "1"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["iterations"] == 2 and cfg["library"] == "rllib"
    assert [s["resumed"] for s in cfg["segments"]] == [False, True]
    assert cfg["checkpoints"] == ["checkpoints/iter_000001", "checkpoints/iter_000002"]
    (lo1, hi1), (lo2, _) = cfg["training_seeds"]["rollouts"]
    assert lo2 == hi1 + 1
    with (run / "metrics.csv").open(newline="") as fh:
        assert [int(r["iteration"]) for r in csv.DictReader(fh)] == [1, 2]
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    obs, _ = env.reset(seed=3)
    actions = load_policy(run / "checkpoints" / "iter_000001", env=env)(obs)
    values = np.stack([actions[a] for a in env.possible_agents])
    assert np.isfinite(values).all() and np.abs(values).max() <= 1.0
