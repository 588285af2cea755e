"""``python -m training.gate_probe``: the gate of the shipped gated set policy over an episode."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")

from training import PRETRAINED_MLP_DIR, gate_probe  # noqa: E402


def test_the_probe_reports_the_gate_the_policy_acts_with(tmp_path, capsys):
    """At N = 10 (9 slots, within the 49 trained) the probed executed |a * g| is that of the policy's own
    actions, the gate lies in (0, 1) and the quantiles are ordered; the JSON lines file holds the printed rows."""
    out = tmp_path / "probe.jsonl"
    assert gate_probe.main(["--size", "10", "--seed", "5001", "--every", "150", "--out", str(out)]) == 0
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert printed == [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["step"] for r in printed] == [0, 150, 300, 450]
    for row in printed:
        assert row["slots_read"] == 9
        assert 0 < row["gate"][0] <= row["gate"][1] <= row["gate"][2] < 1
        assert row["argmin_clearance"][0] <= row["argmin_clearance"][2]
        assert row["executed_abs"] <= row["head_abs"] + 1e-6  # g <= 1 only shrinks the head's proposal


def test_the_probe_reads_the_trained_slot_count_unless_told_otherwise():
    from barswarm_env import barswarm_v0
    from barswarm_env.sizing import sized_kwargs
    from baselines.policies import make_policy
    from training import PRETRAINED_SET_DIR, load_policy

    env = barswarm_v0.parallel_env(**sized_kwargs(60))
    expert = make_policy("expert", env, seed=0)
    for all_slots, read in ((False, 49), (True, 59)):
        policy = load_policy(PRETRAINED_SET_DIR, env=env, all_slots=all_slots)
        first = next(gate_probe.probe_rows(policy, env, expert, seed=5002, every=1000))
        assert first["slots_read"] == read
        assert np.isfinite(first["gate"]).all()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--every", "0"], "--every=0 is invalid: must be >= 1"),
        (["--size", "0"], "--size=0 is invalid: must be >= 1"),
        (["--model", str(PRETRAINED_MLP_DIR), "--size", "10"], "has no gate: train it with --set-gate"),
    ],
)
def test_misuse_is_one_line(argv, message, capsys):
    assert gate_probe.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
