"""Run directories (issue 12, items 16-17): what a fresh run refuses, what --overwrite deletes, what is checked first.

Training subprocesses use tiny budgets (64-128 timesteps on 3 bars) so that these stay quick.
"""

import json
import subprocess
import sys

import pytest

from tests.support.hang import HANG_TIMEOUT, run_module  # noqa: E402
from tests.support.in_process import run_train
from tests.support.optional import require

require("stable_baselines3")

TINY = [
    *("--n-bars", "3", "--env", "max_cycles=16", "--n-envs", "1", "--n-steps", "16", "--batch-size", "48"),
    *("--n-epochs", "1", "--eval-freq", "0", "--eval-episodes", "1", "--no-progress-bar", "--seed", "0"),
]


def _train(*args):
    return run_module("training.train", *args)


def _tree(root) -> dict:
    """{relative path: bytes} of every file under ``root``."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _one_line_error(proc, needle: str) -> str:
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "\n" not in err and "Traceback" not in err and needle in err, err
    return err


def _foreign_folder(out):
    """A folder with a model.zip, a checkpoints/ folder and other files, but no config.json (not one of our runs)."""
    (out / "checkpoints").mkdir(parents=True)
    (out / "model.zip").write_bytes(b"someone else's model")
    (out / "checkpoints" / "notes.txt").write_text("my notes")
    (out / "checkpoints" / "model_5_steps.zip").write_bytes(b"an older experiment")
    (out / "data.csv").write_text("1,2,3\n")


def test_fresh_run_refuses_a_non_empty_folder_that_holds_no_run(tmp_path):
    out = tmp_path / "out"
    _foreign_folder(out)
    before = _tree(out)
    proc = _train(*TINY, "--total-timesteps", "64", "--out", str(out))
    _one_line_error(proc, "is not empty and holds no run")
    assert _tree(out) == before


def test_overwrite_deletes_only_the_files_a_run_writes(tmp_path):
    out = tmp_path / "run"
    first = _train(*TINY, "--total-timesteps", "64", "--checkpoint-freq", "32", "--out", str(out))
    assert first.returncode == 0, first.stderr[-3000:]
    written = set(_tree(out))
    assert {"model.zip", "config.json", "vecnormalize.pkl", "vecnormalize.json"} <= written
    assert any(p.startswith("checkpoints/model_") for p in written) and any(p.startswith("tb/ppo_1/") for p in written)
    foreign = {"checkpoints/notes.txt": b"mine", "tb/README": b"mine too", "tb/ppo_1/plot.png": b"x", "data.csv": b"1"}
    for rel, data in foreign.items():
        (out / rel).write_bytes(data)
    proc = _train(*TINY, "--total-timesteps", "64", "--checkpoint-freq", "100000", "--out", str(out), "--overwrite")
    assert proc.returncode == 0, proc.stderr[-3000:]
    after = _tree(out)
    for rel, data in foreign.items():
        assert after.get(rel) == data, rel
    assert not [p for p in after if p.startswith("checkpoints/model_")]  # the old run's checkpoints are gone
    assert not [p for p in after if p.startswith("tb/ppo_1/events")]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "done" and len(cfg["segments"]) == 1


def test_overwrite_of_a_foreign_folder_keeps_files_that_only_look_alike(tmp_path):
    from training.core.run_dir import clear_run
    from training.sb3.train import RUN_FILES

    out = tmp_path / "out"
    _foreign_folder(out)
    (out / "checkpoints" / "model_final_steps.zip").write_bytes(b"not a step count")
    (out / "tb").mkdir()
    (out / "tb" / "events.out.tfevents.1").write_bytes(b"not in a run's log folder")
    removed = {p.relative_to(out).as_posix() for p in clear_run(out, RUN_FILES)}
    assert removed == {"model.zip", "checkpoints/model_5_steps.zip"}
    assert set(_tree(out)) == {"checkpoints/notes.txt", "checkpoints/model_final_steps.zip", "data.csv"} | {
        "tb/events.out.tfevents.1"
    }


def test_rllib_overwrite_deletes_only_its_checkpoints_and_records(tmp_path):
    from training.core.run_dir import clear_run
    from training.rllib import train as rllib_train

    out = tmp_path / "run"
    ckpt = out / "checkpoints" / "iter_000002"
    (ckpt / "learner_group").mkdir(parents=True)
    (ckpt / "rllib_checkpoint.json").write_text("{}")
    (ckpt / "learner_group" / "state.pkl").write_bytes(b"x")
    (out / "checkpoints" / "notes.txt").write_text("mine")
    for name in ("config.json", "metrics.csv", "other.txt"):
        (out / name).write_text("x")
    clear_run(out, rllib_train.RUN_FILES)
    assert set(_tree(out)) == {"checkpoints/notes.txt", "other.txt"}


def test_rllib_fresh_run_refuses_a_foreign_folder_without_starting_ray(tmp_path):
    out = tmp_path / "out"
    _foreign_folder(out)
    before = _tree(out)
    argv = ["--n-bars", "3", "--env", "max_cycles=20", "--train-batch-size", "60", "--minibatch-size", "60"]
    argv += ["--num-env-runners", "0", "--iterations", "1", "--num-cpus", "1", "--out", str(out)]
    proc = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", *argv], capture_output=True, text=True, timeout=HANG_TIMEOUT
    )
    _one_line_error(proc, "is not empty and holds no run")
    assert _tree(out) == before


@pytest.mark.parametrize(
    "args, message",
    [
        (["--learning-rate", "nan"], "argument --learning-rate: 'nan' is invalid: must be a finite number"),
        (["--learning-rate", "-1"], "--learning-rate=-1.0 is invalid: must be > 0"),
        (["--log-std-init", "nan"], "argument --log-std-init: 'nan' is invalid: must be a finite number"),
        (["--log-std-init", "1e6"], "--log-std-init=1000000.0 is invalid"),
        (["--gae-lambda", "2"], "--gae-lambda=2.0 is invalid"),
        (["--clip-range", "0"], "--clip-range=0.0 is invalid"),
        (["--net-arch", "64", "0"], "--net-arch 64 0 is invalid"),
    ],
)
def test_bad_hyperparameters_are_refused_before_anything_is_written(tmp_path, args, message, capsys):
    out = tmp_path / "run"
    proc = run_train(*TINY, "--total-timesteps", "64", *args, "--out", str(out), capsys=capsys)
    _one_line_error(proc, message)
    assert not out.exists()


def test_a_crash_in_training_is_recorded_as_failed(tmp_path, monkeypatch):
    """Whatever still breaks during learn (here: an injected error), config.json does not stay at "training"."""
    from stable_baselines3 import PPO

    from training.sb3 import train

    def broken_learn(self, *args, **kwargs):
        raise RuntimeError("injected failure")

    monkeypatch.setattr(PPO, "learn", broken_learn)
    out = tmp_path / "run"
    args, given = train.parse_args([*TINY, "--total-timesteps", "64", "--out", str(out)])
    with pytest.raises(RuntimeError, match="injected failure"):
        train.run(train.prepare(args, given))
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "failed" and "injected failure" in cfg["error"]
