"""Tampered run records (issue 26 items 17-20): config.json and vecnormalize.json that do not belong to the model.

Each is refused in one line (a ``ValueError``; ``training.compare`` exits 2) instead of loading
a policy that acts differently or failing deep inside SB3 or numpy. Copies of the shipped runs.
"""

import json
import shutil

import pytest

pytest.importorskip("stable_baselines3")

from training import PRETRAINED_MLP_DIR  # noqa: E402
from training import PRETRAINED_SET_DIR as SET_DIR  # noqa: E402
from training.compare import main as compare_main  # noqa: E402
from training.sb3.policy import load_policy  # noqa: E402


def _copy(src, tmp_path, edit_file, edit):
    run = tmp_path / src.name
    shutil.copytree(src, run)
    record = json.loads((run / edit_file).read_text())
    edit(record)
    (run / edit_file).write_text(json.dumps(record))
    return run


def _refused(run, needle, capsys, tmp_path):
    with pytest.raises(ValueError, match=needle):
        load_policy(run)
    argv = ["--models", str(run), "--baselines", "none", "--episodes", "1", "--no-progress"]
    argv += ["--env", "max_cycles=5", "--out", str(tmp_path / "o")]
    assert compare_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err and err.startswith("training.compare: error:"), err
    assert not (tmp_path / "o").exists()


def test_an_algo_that_is_not_the_models_is_refused(tmp_path, capsys):
    run = _copy(PRETRAINED_MLP_DIR, tmp_path, "config.json", lambda c: c.update(algo="sac"))
    _refused(run, r"names algo 'sac' but .* holds a policy from 'stable_baselines3.common.policies'", capsys, tmp_path)


def _set_rms(key, value):
    def edit(record):
        if key == "var":
            record["obs_rms"]["var"][0] = value
        else:
            record[key] = value

    return edit


@pytest.mark.parametrize(
    "key, value, needle",
    [
        ("var", -1.0, r"obs_rms var holds -1\.0: a variance is >= 0"),
        ("epsilon", -1.0, r"epsilon=-1\.0 must be a number > 0"),
        ("clip_obs", -1.0, r"clip_obs=-1\.0 must be a number > 0"),
        ("clip_obs", 0.0, r"clip_obs=0\.0 must be a number > 0"),
        ("gamma", 1.5, r"gamma=1\.5 must be a number in \(0, 1\]"),
        ("norm_obs", "false", r"norm_obs='false' must be true or false"),
        ("norm_reward", 1, r"norm_reward=1 must be true or false"),
    ],
)
def test_impossible_normalisation_statistics_are_refused(key, value, needle, tmp_path, capsys):
    run = _copy(PRETRAINED_MLP_DIR, tmp_path, "vecnormalize.json", _set_rms(key, value))
    _refused(run, needle, capsys, tmp_path)


def test_a_reordered_pooling_is_refused_against_the_model_file(tmp_path, capsys):
    run = _copy(SET_DIR, tmp_path, "config.json", lambda c: c["policy"].update(pooling=["max", "mean", "sum"]))
    needle = r"policy pooling \['max', 'mean', 'sum'\] in config.json, \['mean', 'max', 'sum'\] in the model"
    _refused(run, needle, capsys, tmp_path)


def test_a_huge_recorded_slot_count_is_refused_before_any_allocation(tmp_path, capsys):
    huge = {"n_slots": 10**12, "size": 7 * 10**12 + 4}
    run = _copy(SET_DIR, tmp_path, "config.json", lambda c: c["observation"].update(huge))
    largest = max(json.loads((SET_DIR / "config.json").read_text())["sizes"]) - 1  # the shipped run's largest N - 1
    _refused(run, rf"observation.n_slots=1000000000000: must be an int from 1 to .* = {largest}\b", capsys, tmp_path)


def test_the_shipped_runs_still_load():
    for run in (PRETRAINED_MLP_DIR, SET_DIR):
        load_policy(run)
