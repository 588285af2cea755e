"""Pair features of the set policy (training.sb3.pair_features): the clearance and its inverse per neighbour slot.

Oracles: shapely's segment distances for the clearance of a real observation, the formula
written out in numpy on the saved weights for the actions (``numpy_actions``), and the
old runs' records (a run without pair features must rebuild exactly as before).
"""

import json

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require
from tests.support.tampered_run import assert_a_record_without_is_refused

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from barswarm_env.sizing import sized_kwargs  # noqa: E402
from tests.support.shapely_oracle import bar_segment  # noqa: E402
from tests.training.sb3.test_set_policy import TINY, _stack, _train, numpy_actions  # noqa: E402
from training import load_policy  # noqa: E402
from training.pretrained_policy import PRETRAINED_SET_DIR  # noqa: E402
from training.sb3.pair_features import (  # noqa: E402
    BOUNDED_CLEARANCE_SCALE,
    INVERSE_CLEARANCE_FLOOR,
    pair_feature_values,
)
from training.sb3.policy import rebuilt_policy_kwargs  # noqa: E402

PAIR = ("--set-pair", "clearance", "--set-pair", "inverse_clearance")


@pytest.fixture(scope="module")
def pair_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pair") / "run"
    proc = _train(*TINY, *PAIR, "--set-pool", "mean", "--set-pool", "sum", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _numpy_pair(contact_radius):
    def features(distance):
        clearance = distance - 2 * contact_radius
        return np.concatenate((clearance, 1 / np.maximum(clearance, INVERSE_CLEARANCE_FLOOR)), axis=-1)

    return features


def test_the_clearance_feature_is_the_shapely_gap_between_the_bodies():
    env = barswarm_v0.parallel_env(n_bars=6, max_cycles=30)
    obs, _ = env.reset(seed=9101)
    world = env.unwrapped
    layout, r = world.obs_layout, world.config.contact_radius
    poses, half = world.poses, world.config.half_lengths
    for i, agent in enumerate(env.possible_agents):
        slots = torch.as_tensor(layout.neighbor_block(obs[agent][None])[0])
        values = pair_feature_values(slots[:, 4:5], ("clearance", "inverse_clearance"), r).numpy()
        gaps = [
            bar_segment(poses[i], half[i]).distance(bar_segment(poses[j], half[j])) - 2 * r
            for j in range(len(poses))
            if j != i
        ]
        np.testing.assert_allclose(np.sort(values[:, 0]), np.sort(gaps), atol=1e-5)
        np.testing.assert_allclose(values[:, 1], 1 / np.maximum(values[:, 0], INVERSE_CLEARANCE_FLOOR), rtol=1e-6)


def test_the_inverse_is_bounded_at_and_beyond_contact():
    distance = torch.tensor([[0.04], [0.0], [0.041], [1.04]])  # touching, overlapping, 1 mm apart, 1 m apart
    values = pair_feature_values(distance, ("inverse_clearance", "clearance"), 0.02).numpy()
    np.testing.assert_allclose(values[:, 1], [0.0, -0.04, 0.001, 1.0], atol=1e-7)
    np.testing.assert_allclose(values[:, 0], [1 / INVERSE_CLEARANCE_FLOOR] * 3 + [1.0], rtol=1e-6)


@pytest.mark.parametrize("env_kwargs", [{"n_bars": 4, "max_cycles": 30}, sized_kwargs(30)])
def test_a_pair_feature_policy_acts_as_the_numpy_oracle_at_any_size(pair_run, env_kwargs):
    env = barswarm_v0.parallel_env(**env_kwargs)
    cfg = json.loads((pair_run / "config.json").read_text())
    assert cfg["policy"]["pair_features"] == ["clearance", "inverse_clearance"]
    radius = cfg["policy"]["contact_radius"]
    assert radius == env.unwrapped.config.contact_radius
    policy = load_policy(pair_run, env=env, all_slots=True)  # the network on every slot
    obs, _ = env.reset(seed=9102)
    stacked = _stack(obs, env.possible_agents)
    own, pools = cfg["policy"]["own_size"], ("mean", "sum")
    expected = numpy_actions(policy.model, stacked, own, pools, pair=_numpy_pair(radius))
    np.testing.assert_allclose(_stack(policy(obs), env.possible_agents), expected, atol=1e-5)
    # without the features the same weights would not even fit: the encoder reads 6 + 2 inputs
    assert policy.model.policy.features_extractor.phi[0].in_features == 8


def test_a_config_that_drops_the_pair_features_is_refused(pair_run, tmp_path):
    assert_a_record_without_is_refused(pair_run, tmp_path, ["pair_features", "contact_radius"], match="pair_features")


def test_a_run_without_pair_features_rebuilds_as_before():
    cfg = json.loads((PRETRAINED_SET_DIR / "config.json").read_text())
    if "pair_features" in cfg["policy"]:  # the shipped policy uses them: check the record of an older run instead
        cfg["policy"] = {k: v for k, v in cfg["policy"].items() if k not in ("pair_features", "contact_radius")}
    kwargs = rebuilt_policy_kwargs(cfg)["features_extractor_kwargs"]
    assert set(kwargs) == {"own_size", "embed", "pooling"}


@pytest.mark.parametrize(
    "extra, message",
    [
        (("--set-pair", "distance"), "--set-pair distance is invalid"),
        (("--set-pair", "clearance", "--set-pair", "clearance"), "--set-pair clearance clearance is invalid"),
        (("--policy", "mlp", "--set-pair", "clearance"), "needs --policy set"),
    ],
)
def test_bad_pair_features_are_one_line_errors(tmp_path, extra, message, capsys):
    out = tmp_path / "run"
    proc = run_train(*TINY, *extra, "--out", str(out), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()


def test_the_bounded_inverse_is_one_at_contact_and_half_at_its_scale():
    # hand-computed: s / (s + max(c, 0)), s = BOUNDED_CLEARANCE_SCALE, r = 0.02 m (c = d - 0.04)
    s = BOUNDED_CLEARANCE_SCALE
    distance = torch.tensor([[0.04], [0.0], [0.04 + s], [1.04]])  # touching, overlapping, c = s, 1 m apart
    values = pair_feature_values(distance, ("bounded_inverse_clearance",), 0.02).numpy()[:, 0]
    np.testing.assert_allclose(values, [1.0, 1.0, 0.5, s / (s + 1.0)], rtol=1e-6)
    # far from contact it is s times the inverse clearance, and it never leaves (0, 1]
    far = torch.tensor([[2.0], [5.0]])
    both = pair_feature_values(far, ("inverse_clearance", "bounded_inverse_clearance"), 0.02).numpy()
    np.testing.assert_allclose(both[:, 1], s * both[:, 0], rtol=0.02)
    crowded = pair_feature_values(torch.linspace(-0.1, 3.0, 64)[:, None], ("bounded_inverse_clearance",), 0.02)
    assert bool(((crowded > 0) & (crowded <= 1)).all())
