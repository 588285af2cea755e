"""The set policy's far pool (``training.train --set-near-slots K``, ``training.sb3.set_policy``).

Oracles: the network written out in numpy from the saved weights (``test_set_policy.numpy_mean`` with the encoder
on the nearest K slots and the far pool of the others); the far pool against the bars beyond each bar's K nearest
read from the world's poses (``tests.support.far_bars``); the records of runs without the option.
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
from tests.support.far_bars import far_bars  # noqa: E402
from tests.training.sb3.test_set_policy import TINY, _stack, _train, numpy_mean  # noqa: E402
from training import load_policy  # noqa: E402
from training.pretrained_policy import PRETRAINED_SET_DIR  # noqa: E402
from training.sb3.policy import rebuilt_policy_kwargs  # noqa: E402
from training.sb3.set_policy import FAR_POOL_FIELDS, check_near_slots  # noqa: E402

NEAR = 2


@pytest.fixture(scope="module")
def near_run(tmp_path_factory):
    """A gated set policy on sizes 3 and 5 (4 slots), its encoder on the nearest 2, cloned from the expert."""
    out = tmp_path_factory.mktemp("near") / "run"
    extra = ("--set-near-slots", str(NEAR), "--set-gate", "--bc-warmstart", "2", "--bc-epochs", "2")
    proc = _train(*TINY, *extra, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.parametrize("env_kwargs", [{"n_bars": 5, "max_cycles": 30}, sized_kwargs(20)])
def test_the_policy_is_the_numpy_oracle_with_the_far_pool(near_run, env_kwargs):
    """At N = 20 most slots are far ones; the gate (psi at its start, g < 1) reads the near slots only, so the
    head's mean from the oracle, times the gate of the near slots, is the policy's action."""
    env = barswarm_v0.parallel_env(**env_kwargs)
    policy = load_policy(near_run, env=env, all_slots=True)
    obs, _ = env.reset(seed=9001)
    stacked = _stack(obs, env.possible_agents).astype(np.float32)
    net = policy.model.policy
    own = json.loads((near_run / "config.json").read_text())["policy"]["own_size"]
    mean = numpy_mean(policy.model, stacked, own, pair=None, near_slots=NEAR)
    with torch.no_grad():
        tensor = torch.as_tensor(stacked)
        per_slot, _ = net.slot_gates(tensor, torch.as_tensor(mean, dtype=torch.float32))
    assert per_slot.shape[1] == NEAR  # the gate's min runs over the near slots
    gated = mean * per_slot.amin(dim=1).numpy()
    np.testing.assert_allclose(policy.act(stacked), np.clip(gated, -1, 1), atol=1e-5)
    assert np.abs(policy.act(stacked)).max() > 0


def test_the_far_pool_is_the_bars_beyond_the_nearest_read_from_the_world():
    env = barswarm_v0.parallel_env(**sized_kwargs(20))
    obs, _ = env.reset(seed=9002)
    stacked = torch.as_tensor(_stack(obs, env.possible_agents), dtype=torch.float32)
    from training.sb3.set_policy import SetFeaturesExtractor

    own = env.unwrapped.obs_layout.own_size
    extractor = SetFeaturesExtractor(env.observation_space(env.possible_agents[0]), own, near_slots=5)
    with torch.no_grad():
        pool = extractor.far_pool(stacked).numpy()
    assert pool.shape == (20, len(FAR_POOL_FIELDS))
    for i, (far, body, dtheta) in enumerate(far_bars(env, 5)):
        want = np.r_[body.sum(axis=0), np.sin(dtheta).sum(), len(far)] / 5
        np.testing.assert_allclose(pool[i], want, atol=1e-4)
    assert extractor.features_dim == own + 2 * 64 + len(FAR_POOL_FIELDS)


def test_permuting_far_slots_and_padding_leave_the_far_pool_unchanged():
    env = barswarm_v0.parallel_env(**sized_kwargs(20))
    obs, _ = env.reset(seed=9003)
    stacked = _stack(obs, env.possible_agents).astype(np.float32)
    layout = env.unwrapped.obs_layout
    from training.sb3.set_policy import SetFeaturesExtractor

    extractor = SetFeaturesExtractor(env.observation_space(env.possible_agents[0]), layout.own_size, near_slots=5)
    block = layout.neighbor_block(stacked)
    rng = np.random.default_rng(9003)
    permuted = stacked.copy()
    for r in range(len(stacked)):
        order = np.r_[np.arange(5), 5 + rng.permutation(layout.n_slots - 5)]
        permuted[r, layout.neighbors] = block[r, order].ravel()
    padded = np.concatenate((stacked, np.zeros((len(stacked), 3 * block.shape[-1]), np.float32)), axis=1)
    with torch.no_grad():
        base = extractor(torch.as_tensor(stacked))
        np.testing.assert_allclose(extractor(torch.as_tensor(permuted)), base, atol=1e-5)
        np.testing.assert_allclose(extractor(torch.as_tensor(padded)), base, atol=1e-6)
    assert not np.array_equal(permuted, stacked)


def test_the_run_records_near_slots_and_a_config_that_drops_it_is_refused(near_run, tmp_path):
    cfg = json.loads((near_run / "config.json").read_text())
    assert cfg["policy"]["near_slots"] == NEAR
    assert rebuilt_policy_kwargs(cfg)["features_extractor_kwargs"]["near_slots"] == NEAR
    assert_a_record_without_is_refused(near_run, tmp_path, ["near_slots"], match="near_slots")


def test_a_run_without_near_slots_rebuilds_as_before():
    cfg = json.loads((PRETRAINED_SET_DIR / "config.json").read_text())
    assert "near_slots" not in cfg["policy"]
    assert "near_slots" not in rebuilt_policy_kwargs(cfg)["features_extractor_kwargs"]


@pytest.mark.parametrize(
    ("value", "message"),
    [(0, "near_slots=0 is invalid"), (True, "near_slots=True is invalid"), (2.0, "near_slots=2.0 is invalid")],
)
def test_bad_near_slots_are_refused_naming_the_field(value, message):
    with pytest.raises(ValueError, match=message):
        check_near_slots(value)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--set-near-slots", "0"), "--set-near-slots 0 is invalid: must be >= 1 (slots the encoder reads)"),
        (("--policy", "mlp", "--set-near-slots", "3"), "--set-near-slots 3 needs --policy set, not --policy mlp"),
    ],
)
def test_cli_misuse_of_near_slots_is_one_line(tmp_path, extra, message, capsys):
    out = tmp_path / "run"
    args = list(TINY)
    if "mlp" in extra:  # an MLP: no --sizes
        cut = args.index("--sizes")
        args = [*args[:cut], *args[cut + 3 :]]
    proc = run_train(*args, *extra, "--out", str(out), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()


def test_init_from_a_near_slots_run_needs_the_same_near_slots(near_run, tmp_path, capsys):
    out = tmp_path / "run"
    extra = ("--set-gate", "--init-from", str(near_run))
    proc = run_train(*TINY, *extra, "--set-near-slots", "3", "--out", str(out), capsys=capsys)
    assert proc.returncode == 2
    assert "near_slots" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()
