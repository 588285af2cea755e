"""``python -m training.far_slots_probe``: the expert on its nearest slots, with a pooled cue of the others."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from barswarm_env.metrics import consensus_torque
from barswarm_env.sizing import sized_kwargs
from baselines.policies import POLICIES
from baselines.swarm_law import SwarmLawPolicy
from tests.support.far_bars import far_bars
from tests.support.in_process import run_main
from training import far_slots_probe
from training.far_slots_probe import NearestSlotsExpert

N, KEEP, SEED = 20, 6, 5000


def _stacked(env, seed=SEED):
    obs, _ = env.reset(seed=seed)
    return np.stack([obs[a] for a in env.agents]).astype(float)


@pytest.fixture
def registry_restored(monkeypatch):
    """The command registers its policies: the test's registrations end with the test."""
    POLICIES.load_plugins()
    monkeypatch.setattr(POLICIES, "_descriptions", dict(POLICIES._descriptions))
    monkeypatch.setattr(POLICIES, "_factories", dict(POLICIES._factories))


def test_without_a_cue_it_is_the_expert_of_an_env_that_observes_only_the_nearest_slots():
    """Oracle: the env's own ``observed_neighbors`` cut (the same state, KEEP slots) under the plain expert."""
    full = barswarm_v0.parallel_env(**sized_kwargs(N))
    cut = barswarm_v0.parallel_env(**{**sized_kwargs(N), "observed_neighbors": KEEP})
    probe = NearestSlotsExpert(full, KEEP)
    reference = SwarmLawPolicy(cut)
    got, want = probe.body_velocity(_stacked(full)), reference.body_velocity_numpy(_stacked(cut))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.abs(got).max() > 0.01  # the law acts at this spawn


def test_every_variant_is_the_expert_when_it_keeps_every_slot():
    env = barswarm_v0.parallel_env(**sized_kwargs(N))
    obs = _stacked(env)
    want = SwarmLawPolicy(env).body_velocity_numpy(obs)
    for cue in far_slots_probe.CUES.values():
        np.testing.assert_array_equal(NearestSlotsExpert(env, N - 1, cue).body_velocity(obs), want)


def test_the_cue_is_the_pull_and_the_torques_of_the_bars_beyond_the_nearest_from_the_true_poses():
    """Oracle: the world's poses. The far bars are those outside each bar's KEEP nearest by segment distance
    (the env's pair distances); pull: attraction * their midpoints relative to the bar, in its frame; turn: the
    sum of consensus_torque(theta_j - theta_i) over them."""
    env = barswarm_v0.parallel_env(**sized_kwargs(N))
    obs = _stacked(env)
    cfg = env.unwrapped.config
    cue = NearestSlotsExpert(env, KEEP, ("pull", "turn")).far_cue(obs)
    for i, (_, body, dtheta) in enumerate(far_bars(env, KEEP)):
        np.testing.assert_allclose(cue[i, :2], cfg.attraction * body.sum(axis=0), atol=1e-5)
        torque = consensus_torque(dtheta, cfg.consensus_gain, cfg.consensus).sum()
        np.testing.assert_allclose(cue[i, 2], torque, atol=1e-5)
    pull_only = NearestSlotsExpert(env, KEEP, ("pull",)).far_cue(obs)
    np.testing.assert_array_equal(pull_only[:, :2], cue[:, :2])
    assert not pull_only[:, 2].any() and np.abs(cue[:, 2]).max() > 1e-3


@pytest.mark.parametrize(
    ("keep", "cue", "error", "message"),
    [
        (0, (), ValueError, "keep=0 is invalid: must be >= 1"),
        (2.5, (), TypeError, "keep=2.5 is invalid: must be an int >= 1"),
        (True, (), TypeError, "keep=True is invalid"),
        (3, ("push",), ValueError, "cue=('push',) is invalid: its terms must be 'pull' or 'turn'"),
    ],
)
def test_bad_settings_are_refused_naming_the_field(keep, cue, error, message):
    env = barswarm_v0.parallel_env(**sized_kwargs(5))
    with pytest.raises(error, match=message.replace("(", r"\(").replace(")", r"\)")):
        NearestSlotsExpert(env, keep, cue)


def test_the_command_evaluates_the_probe_policies(tmp_path, capsys, registry_restored):
    out = tmp_path / "probe"
    argv = ["--keep", "2", "--policies", "nearest_expert,nearest_expert_pull_turn", "--sizes", "5"]
    proc = run_main(far_slots_probe.main, *argv, "--episodes", "1", "--seed", str(SEED), "--out", out, capsys=capsys)
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["policy"] for r in rows] == ["nearest_expert", "nearest_expert_pull_turn"]
    assert all(r["seed"] == str(SEED) and r["n_bars"] == "5" for r in rows)
    assert "nearest 2 slots" in POLICIES["nearest_expert_pull_turn"]


def test_a_bad_keep_is_one_line(tmp_path, capsys, registry_restored):
    proc = run_main(far_slots_probe.main, "--keep", "0", "--policies", "nearest_expert", capsys=capsys)
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert last.endswith("--keep: keep=0 is invalid: must be >= 1 (slots read by the law)"), proc.stderr
