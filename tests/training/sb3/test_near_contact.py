"""Near-contact weighting of behaviour cloning (training.sb3.near_contact, --bc-near-weight).

Oracles: shapely's gaps between the bars for each row's smallest clearance, and duplicated rows
for the weighted loss (a row of integer weight k weighs as k copies of it in a full-batch fit).
"""

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0, make_config  # noqa: E402
from tests.support.shapely_oracle import bar_segment  # noqa: E402
from tests.training.sb3.test_dagger import SIZED, tiny_args, tiny_model  # noqa: E402
from training.core.seeds import demo_seed_base  # noqa: E402
from training.sb3 import imitation  # noqa: E402
from training.sb3.imitation import behaviour_clone, collect_demonstrations, warm_start_groups  # noqa: E402
from training.sb3.near_contact import NearContactWeight, min_clearance  # noqa: E402


def shapely_min_gaps(world) -> np.ndarray:
    poses, half, r = world.poses, world.config.half_lengths, world.config.contact_radius
    segments = [bar_segment(p, h) for p, h in zip(poses, half)]
    return np.array([
        min(s.distance(t) for j, t in enumerate(segments) if j != i) - 2 * r for i, s in enumerate(segments)
    ])  # fmt: skip


@pytest.mark.parametrize("observed", [5, 2])  # every neighbour observed, or the 2 nearest (nearest first)
def test_each_rows_min_clearance_is_the_shapely_gap_to_the_nearest_bar(observed):
    config = make_config(n_bars=6, max_cycles=4, spawn_size=2.0, observed_neighbors=observed)
    env = barswarm_v0.parallel_env(config=config)
    obs, _ = env.reset(seed=9102)
    world = env.unwrapped
    stacked = np.stack([obs[a] for a in env.possible_agents])
    gaps = shapely_min_gaps(world)
    np.testing.assert_allclose(min_clearance(stacked, world.obs_layout, config.contact_radius), gaps, atol=1e-5)
    demos = collect_demonstrations(config, 1, 9102)  # its first step's rows are the reset's observations
    np.testing.assert_allclose(demos.min_clearance[:6], gaps, atol=1e-5)
    assert demos.min_clearance.shape == (len(demos),)
    assert np.all(demos.thin(5).min_clearance == demos.min_clearance[demos.thin_mask(5)])


def test_a_row_with_no_neighbour_is_far_and_the_weights_follow_the_threshold():
    config = make_config(n_bars=3, observed_neighbors=2)
    layout = barswarm_v0.parallel_env(config=config).unwrapped.obs_layout
    obs = np.zeros((2, layout.size), np.float32)
    block = layout.neighbor_block(obs)  # a view: row 0 has one present neighbour at 0.05 m, row 1 none
    block[0, 1, 4], block[0, 1, 6], block[0, 0, 4] = 0.05, 1.0, 0.001  # slot 0's 0.001 m is absent: ignored
    clearance = min_clearance(obs, layout, 0.02)
    np.testing.assert_allclose(clearance, [0.05 - 0.04, np.inf], rtol=1e-5)
    near = NearContactWeight(weight=4.0, clearance=0.02)
    np.testing.assert_array_equal(near.row_weights(np.array([0.019, 0.02, -0.01, np.inf])), [4, 1, 4, 1])
    assert not NearContactWeight().active and near.active


def _fit_copy(obs, actions, weights=None):
    torch.manual_seed(0)
    model, _ = tiny_model(tiny_args())
    behaviour_clone(model.policy, obs, actions, obs[:4], actions[:4], epochs=3, batch_size=10**6, train_weights=weights)
    return [p.detach().clone() for p in model.policy.parameters()]


def test_an_integer_weight_counts_a_row_as_that_many_copies():
    torch.set_num_threads(1)
    _, configs = tiny_model(tiny_args())
    demos = collect_demonstrations(configs[1], 1, demo_seed_base(0))
    obs, actions = demos.obs, demos.actions
    weights = np.where(np.arange(len(obs)) % 3 == 0, 3.0, 1.0).astype(np.float32)
    copies = np.repeat(np.arange(len(obs)), weights.astype(int))
    weighted, duplicated = _fit_copy(obs, actions, weights), _fit_copy(obs[copies], actions[copies])
    plain = _fit_copy(obs, actions)
    for w, d in zip(weighted, duplicated):
        torch.testing.assert_close(w, d, rtol=1e-4, atol=1e-6)
    assert any(not torch.allclose(w, p) for w, p in zip(weighted, plain))  # the weights changed the fit


def test_the_warm_start_weights_exactly_the_near_contact_rows(monkeypatch):
    torch.set_num_threads(1)
    model, configs = tiny_model(tiny_args())
    groups = imitation.collect_sized_demonstrations(configs, 2, demo_seed_base(0))
    seen = {}
    real = imitation.behaviour_clone

    def spy(*args, train_weights=None, **kwargs):
        seen["weights"], seen["n"] = train_weights, len(args[1])
        return real(*args, train_weights=train_weights, **kwargs)

    monkeypatch.setattr(imitation, "behaviour_clone", spy)
    train = np.concatenate([g.demos.split(0.2)[0].min_clearance for g in groups])  # the training episodes' rows
    threshold = float(np.median(train))  # so that both kinds of rows are there
    near = NearContactWeight(weight=5.0, clearance=threshold)
    warm_start_groups(model, groups, epochs=1, batch_size=64, value_epochs=0, near=near)
    assert seen["n"] == len(train) and 0 < np.mean(train < threshold) < 1
    np.testing.assert_array_equal(seen["weights"], np.where(train < threshold, 5.0, 1.0))
    warm_start_groups(model, groups, epochs=1, batch_size=64, value_epochs=0)
    assert seen["weights"] is None  # off by default
    with pytest.raises(ValueError, match="weight=0.5 is invalid"):
        warm_start_groups(model, groups, epochs=1, value_epochs=0, near=NearContactWeight(weight=0.5))


@pytest.mark.parametrize(
    "args, message",
    [
        ([*SIZED, "--bc-near-weight", "0.5"], "--bc-near-weight=0.5 is invalid: must be >= 1 (1: off)"),
        ([*SIZED, "--bc-near-weight", "3", "--bc-near-clearance", "0"], "--bc-near-clearance=0.0 is invalid"),
        (["--bc-near-weight", "3"], "--bc-near-weight=3.0 needs --bc-warmstart"),
    ],
)
def test_bad_near_contact_options_are_one_line_errors(args, message, tmp_path, capsys):
    proc = run_train(*args, "--out", str(tmp_path / "run"), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
