"""Command-line errors (issue 12, item 18): one line on stderr, exit status 2, no traceback, nothing lost.

Covers barswarm-eval (baselines.evaluate), training.compare, training.train and barswarm-rllib
(whose run-directory checks come before Ray starts). Damaged model files are made from a
copy of the shipped MLP run (training/pretrained_mlp). The cases of --out, --seed and argparse run each tool
through ``python -m``; the damaged-file cases call ``main`` in process (``tests.support.in_process``).
"""

import json
import shutil
import subprocess
import sys

import pytest

from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from tests.support.in_process import run_main, run_train
from training import PRETRAINED_MLP_DIR

EVAL_TINY = ["--policies", "idle", "--episodes", "1", "--env", "max_cycles=5", "--no-progress"]
COMPARE_TINY = ["--baselines", "idle", "--episodes", "1", "--env", "max_cycles=5", "--no-progress"]
TRAIN_TINY = ["--n-bars", "3", "--env", "max_cycles=16", "--n-envs", "1", "--total-timesteps", "64"]
RLLIB_TINY = ["--n-bars", "3", "--iterations", "1"]
TOOLS = {
    "eval": ("baselines.evaluate", EVAL_TINY),
    "compare": ("training.compare", COMPARE_TINY),
    "train": ("training.train", TRAIN_TINY),
    "rllib": ("training.rllib_train", RLLIB_TINY),
}


def _run(module, *args):
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=HANG_TIMEOUT)


def _one_line_error(proc, needle: str) -> str:
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "\n" not in err and "Traceback" not in err, err
    assert needle in err, err
    return err


# ------------------------------------------------------------------ --out, --seed
@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_out_that_is_a_file_is_refused(tool, tmp_path):
    module, tiny = TOOLS[tool]
    target = tmp_path / "results.txt"
    target.write_text("keep me")
    _one_line_error(_run(module, *tiny, "--out", str(target)), "is a file, not a directory")
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("tool", sorted(TOOLS))
@pytest.mark.parametrize("where", ["under_a_file", "proc"])
def test_out_that_cannot_be_written_is_refused(tool, where, tmp_path):
    """Below a regular file, or in /proc (which refuses new entries, even for root)."""
    module, tiny = TOOLS[tool]
    if where == "under_a_file":
        (tmp_path / "plain").write_text("x")
        out = tmp_path / "plain" / "sub" / "run"
    else:
        out = "/proc/barswarm-no-such-dir/run"
    _one_line_error(_run(module, *tiny, "--out", str(out)), "is not writable")


@pytest.mark.parametrize("tool", ["eval", "compare"])
def test_negative_seed_is_refused(tool, tmp_path):
    module, tiny = TOOLS[tool]
    _one_line_error(_run(module, *tiny, "--seed", "-5", "--out", str(tmp_path / "o")), "--seed=-5 is invalid")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_argparse_errors_are_one_line(tool, tmp_path):
    module, tiny = TOOLS[tool]
    flag = "--episodes" if tool in ("eval", "compare") else "--seed"
    _one_line_error(_run(module, *tiny, flag, "many", "--out", str(tmp_path / "o")), "invalid int value: 'many'")


@pytest.mark.parametrize("flag, value", [("--lr", "nan"), ("--lr", "-1"), ("--gae-lambda", "2"), ("--clip-param", "0")])
def test_rllib_refuses_bad_hyperparameters(tmp_path, flag, value):
    _one_line_error(_run("training.rllib_train", *RLLIB_TINY, flag, value, "--out", str(tmp_path / "o")), flag)
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------- eval specifics
def test_eval_refuses_an_empty_policy_list():
    _one_line_error(_run("baselines.evaluate", *EVAL_TINY, "--policies", ""), "names no policy")


def test_eval_refuses_gif_without_out():
    _one_line_error(_run("baselines.evaluate", *EVAL_TINY, "--gif"), "--gif needs --out")


@pytest.mark.parametrize("tool", ["eval", "compare"])
def test_results_folder_is_never_overwritten_silently(tool, tmp_path):
    module, tiny = TOOLS[tool]
    out = tmp_path / "results"
    first = _run(module, *tiny, "--out", str(out))
    assert first.returncode == 0, first.stderr[-3000:]
    (out / "my_notes.txt").write_text("mine")
    summary = (out / "summary.json").read_text()
    _one_line_error(_run(module, *tiny, "--seed", "7", "--out", str(out)), "is not empty")
    assert (out / "summary.json").read_text() == summary
    again = _run(module, *tiny, "--seed", "7", "--out", str(out), "--overwrite")
    assert again.returncode == 0, again.stderr[-3000:]
    assert json.loads((out / "summary.json").read_text())["policies"]["idle"]["episodes"][0]["seed"] == 7
    assert (out / "my_notes.txt").read_text() == "mine"
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1  # the old run's lines were removed


# --------------------------------------------------------- damaged model files
def _model_copy(tmp_path):
    run = tmp_path / "model"
    shutil.copytree(PRETRAINED_MLP_DIR, run, ignore=shutil.ignore_patterns("checkpoints", "tb"))
    return run


def _truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _damage_config_invalid(run):
    (run / "config.json").write_text('{"algo": "ppo", "env": ')


def _damage_config_incomplete(run):
    cfg = json.loads((run / "config.json").read_text())
    del cfg["observation"]
    (run / "config.json").write_text(json.dumps(cfg))


def _damage_model(run):
    _truncate(run / "model.zip")


def _damage_model_member(run):
    import zipfile

    with zipfile.ZipFile(run / "model.zip") as src:
        members = {n: src.read(n) for n in src.namelist() if n != "policy.pth"}
    with zipfile.ZipFile(run / "model.zip", "w") as dst:
        for name, data in members.items():
            dst.writestr(name, data)


def _damage_pickle(run):
    (run / "vecnormalize.json").unlink()  # an older run: statistics only as SB3's pickle
    _truncate(run / "vecnormalize.pkl")


def _damage_stats_json(run):
    _truncate(run / "vecnormalize.json")


@pytest.mark.parametrize(
    "damage, message",
    [
        (_damage_config_invalid, "is not valid JSON"),
        (_damage_config_incomplete, "is incomplete: it has no 'observation.size'"),
        (_damage_model, "truncated"),
        (_damage_model_member, "lacks policy.pth"),
        (_damage_pickle, "vecnormalize.pkl is truncated"),
        (_damage_stats_json, "vecnormalize.json is damaged"),
    ],
)
def test_compare_refuses_damaged_model_files_in_one_line(damage, message, tmp_path, capsys):
    """In process (``main``): the entry point's own exit and stderr are the tests above."""
    from training.compare import main

    run = _model_copy(tmp_path)
    damage(run)
    out = tmp_path / "cmp"
    _one_line_error(run_main(main, *COMPARE_TINY, "--models", run, "--out", out, capsys=capsys), message)
    assert not out.exists()


def test_train_resume_refuses_a_damaged_config_in_one_line(tmp_path, capsys):
    run = _model_copy(tmp_path)
    _damage_config_invalid(run)
    _one_line_error(run_train("--resume", "--out", run, capsys=capsys), "is not valid JSON")
    (run / "config.json").write_text(json.dumps({"args": {"n_envs": "eight"}, "algo": "ppo", "env": {}}))
    _one_line_error(run_train("--resume", "--out", run, capsys=capsys), "is incomplete")
    cfg = json.loads((PRETRAINED_MLP_DIR / "config.json").read_text())
    cfg["args"]["n_envs"] = "eight"
    (run / "config.json").write_text(json.dumps(cfg))
    _one_line_error(run_train("--resume", "--out", run, capsys=capsys), "args.n_envs = 'eight' is not of type int")


# ------------------------------------------------- finished episodes are kept
def _fail_on_call(monkeypatch, module, call: int):
    real = module.run_episode
    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            raise FloatingPointError("injected failure")
        return real(*args, **kwargs)

    monkeypatch.setattr(module, "run_episode", flaky)


@pytest.mark.parametrize("tool", ["eval", "compare"])
def test_a_failing_episode_keeps_the_finished_ones(tool, tmp_path, monkeypatch, capsys):
    import baselines.evaluate as evaluate
    import baselines.evaluation.rollout as core
    import training.compare as compare

    module = evaluate if tool == "eval" else compare
    _fail_on_call(monkeypatch, core, call=3)  # both commands roll out through the evaluation core
    out = tmp_path / "results"
    tiny = [*(EVAL_TINY if tool == "eval" else COMPARE_TINY)]
    tiny[tiny.index("--episodes") + 1] = "4"
    assert module.main([*tiny, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "injected failure" in err and "the 2 finished episodes" in err
    lines = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [(r["policy"], r["seed"]) for r in lines] == [("idle", 1000), ("idle", 1001)]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "injected failure" in summary["error"]
    assert [e["seed"] for e in summary["policies"]["idle"]["episodes"]] == [1000, 1001]
