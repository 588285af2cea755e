"""The set policy (training.sb3.set_policy) and varied-size training (training.sb3.mixed_sizes).

Oracles: an independent numpy forward pass of the saved weights (the DeepSets formula
written out), permutations and padding of the observation, standalone
``BarSwarmVecEnv`` groups for the mixed VecEnv, SB3's own ``VecCheckNan`` and PPO loop.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0, make_config  # noqa: E402
from barswarm_env.observations import NEIGHBOR, ObservationLayout  # noqa: E402
from barswarm_env.sizing import sized_kwargs  # noqa: E402
from tests.support.hang import HANG_TIMEOUT, run_module  # noqa: E402
from training import load_policy  # noqa: E402
from training.core.layout import LayoutMismatchError  # noqa: E402
from training.sb3.mixed_sizes import GROUP_SEED_STRIDE, MixedSizeVecEnv, sized_config  # noqa: E402
from training.sb3.set_policy import SetFeaturesExtractor  # noqa: E402
from training.sb3.vec_env import BarSwarmVecEnv  # noqa: E402

TINY = [
    *("--policy", "set", "--sizes", "3", "5", "--n-bars", "5", "--env", "max_cycles=30"),
    *("--n-envs", "2", "--n-steps", "16", "--batch-size", "64", "--n-epochs", "1", "--set-embed", "8", "8"),
    *("--net-arch", "16", "16", "--checkpoint-freq", "100000", "--eval-freq", "0", "--eval-episodes", "1"),
    *("--total-timesteps", "400", "--no-progress-bar"),
]


def _train(*args):
    return run_module("training.train", *args)


@pytest.fixture(scope="module")
def set_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("set") / "run"
    proc = _train(*TINY, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _stack(obs, agents):
    return np.stack([obs[a] for a in agents])


@pytest.fixture(scope="module")
def sum_run(tmp_path_factory):
    """A set policy pooling by mean and sum, warm-started by cloning the expert at both sizes."""
    out = tmp_path_factory.mktemp("sum") / "run"
    pools = ("--set-pool", "mean", "--set-pool", "sum")
    proc = _train(*TINY, *pools, "--bc-warmstart", "2", "--bc-epochs", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def numpy_actions(model, obs: np.ndarray, own_size: int, pooling=("mean", "max"), pair=None) -> np.ndarray:
    """The deterministic PPO action written out in numpy from the weights: the DeepSets oracle.

    ``pair``: a function of the slots' distances (rows, slots, 1) -> pair features appended to the encoder input.
    """
    return np.clip(numpy_mean(model, obs, own_size, pooling, pair), -1.0, 1.0)


def numpy_mean(
    model, obs: np.ndarray, own_size: int, pooling=("mean", "max"), pair=None, near_slots=None
) -> np.ndarray:
    """``numpy_actions`` before the clipping to the action box: the head's Gaussian mean. ``near_slots`` K: the
    encoder reads the first K slots and the features end with the far pool of the others (``numpy_far_pool``)."""
    sd = {k: v.detach().cpu().numpy().astype(np.float64) for k, v in model.policy.state_dict().items()}
    obs = np.asarray(obs, dtype=np.float64)
    k = (obs.shape[1] - own_size) // NEIGHBOR.size
    slots = obs[:, own_size:].reshape(len(obs), k, NEIGHBOR.size)
    far = [] if near_slots is None else [numpy_far_pool(slots[:, near_slots:], near_slots)]
    slots = slots if near_slots is None else slots[:, :near_slots]
    fields = np.concatenate(
        [
            slots[..., f]
            for f in (NEIGHBOR.rel_position, NEIGHBOR.rel_orientation, NEIGHBOR.distance, NEIGHBOR.half_length)
        ],
        axis=-1,
    )
    h = fields if pair is None else np.concatenate((fields, pair(slots[..., NEIGHBOR.distance])), axis=-1)
    n_layers = len([key for key in sd if key.startswith("features_extractor.phi.") and key.endswith(".weight")])
    for i in range(n_layers):
        h = np.maximum(
            0.0, h @ sd[f"features_extractor.phi.{2 * i}.weight"].T + sd[f"features_extractor.phi.{2 * i}.bias"]
        )
    present = slots[..., NEIGHBOR.present][..., 0] > 0.5
    reducers = {"mean": np.mean, "max": np.max, "sum": np.sum}
    pooled = {name: np.zeros((len(obs), h.shape[-1])) for name in pooling}
    for r in range(len(obs)):
        if present[r].any():
            for name in pooling:
                pooled[name][r] = reducers[name](h[r, present[r]], axis=0)
    x = np.concatenate((obs[:, :own_size], *(pooled[name] for name in pooling), *far), axis=1)
    i = 0
    while f"mlp_extractor.policy_net.{2 * i}.weight" in sd:
        x = np.tanh(x @ sd[f"mlp_extractor.policy_net.{2 * i}.weight"].T + sd[f"mlp_extractor.policy_net.{2 * i}.bias"])
        i += 1
    return x @ sd["action_net.weight"].T + sd["action_net.bias"]


def numpy_far_pool(far: np.ndarray, near_slots: int) -> np.ndarray:
    """(B, 4) the far pool written out: sums over the present slots of ``far`` (B, F, slot size) of the relative
    position, the orientation sine and 1, each divided by ``near_slots``."""
    present = far[..., NEIGHBOR.present][..., 0] > 0.5
    rel = np.where(present[..., None], far[..., NEIGHBOR.rel_position], 0.0).sum(axis=1)
    sin = np.where(present, far[..., NEIGHBOR.rel_orientation][..., 0], 0.0).sum(axis=1)
    return np.column_stack((rel, sin, present.sum(axis=1))) / near_slots


# ----------------------------------------------------------------- the policy
@pytest.mark.parametrize(
    "env_kwargs, n_slots",
    [({"n_bars": 4, "max_cycles": 30}, 3), ({"n_bars": 10, "max_cycles": 30}, 9), (sized_kwargs(30), 29)],
)
def test_same_weights_act_on_any_slot_count_as_the_numpy_oracle(set_run, env_kwargs, n_slots):
    env = barswarm_v0.parallel_env(**env_kwargs)
    assert env.unwrapped.obs_layout.n_slots == n_slots
    cfg = json.loads((set_run / "config.json").read_text())
    assert cfg["observation"]["n_slots"] == 4  # trained on 4 slots (the largest size 5, minus one)
    # the layout check passes although the slot count differs; all_slots: the network reads every slot
    policy = load_policy(set_run, env=env, all_slots=True)
    obs, _ = env.reset(seed=9001)
    stacked = _stack(obs, env.possible_agents)
    actions = _stack(policy(obs), env.possible_agents)
    np.testing.assert_allclose(actions, numpy_actions(policy.model, stacked, cfg["policy"]["own_size"]), atol=1e-5)
    assert np.abs(actions).max() > 0  # not a constant zero output


@pytest.mark.parametrize(
    "env_kwargs", [{"n_bars": 4, "max_cycles": 30}, {"n_bars": 10, "max_cycles": 30}, sized_kwargs(30)]
)
def test_by_default_a_set_policy_reads_its_trained_slot_count_of_nearest_neighbours(set_run, env_kwargs):
    """The default policy acts as the numpy oracle on each observation's own block and first 4 slots (the
    run's n_slots; the env orders slots nearest first); with at most 4 slots that is the whole observation."""
    env = barswarm_v0.parallel_env(**env_kwargs)
    policy = load_policy(set_run, env=env)
    assert policy.max_slots == 4 and load_policy(set_run, env=env, all_slots=True).max_slots is None
    layout = env.unwrapped.obs_layout
    obs, _ = env.reset(seed=9004)
    stacked = _stack(obs, env.possible_agents)
    d = layout.neighbor_block(stacked)[..., NEIGHBOR.distance][..., 0]
    present = layout.neighbor_block(stacked)[..., NEIGHBOR.present][..., 0] > 0.5
    assert np.all(np.diff(np.where(present, d, np.inf), axis=1) >= 0)  # nearest first: the first 4 are the nearest
    nearest = stacked[:, : layout.own_size + 4 * NEIGHBOR.size]
    own_size = json.loads((set_run / "config.json").read_text())["policy"]["own_size"]
    actions = _stack(policy(obs), env.possible_agents)
    np.testing.assert_allclose(actions, numpy_actions(policy.model, nearest, own_size), atol=1e-5)
    whole = numpy_actions(policy.model, stacked, own_size)
    if layout.n_slots <= 4:
        np.testing.assert_allclose(actions, whole, atol=1e-5)
    else:  # the far slots would have changed the action: the cut is real
        assert not np.allclose(actions, whole, atol=1e-4)


@pytest.mark.parametrize("env_kwargs", [{"n_bars": 4, "max_cycles": 30}, sized_kwargs(30)])
def test_a_sum_pooled_policy_acts_as_the_numpy_oracle_at_any_size(sum_run, env_kwargs):
    env = barswarm_v0.parallel_env(**env_kwargs)
    cfg = json.loads((sum_run / "config.json").read_text())
    assert cfg["policy"]["pooling"] == ["mean", "sum"]
    policy = load_policy(sum_run, env=env, all_slots=True)
    assert policy.model.policy.features_extractor.features_dim == 4 + 2 * 8
    obs, _ = env.reset(seed=9003)
    stacked = _stack(obs, env.possible_agents)
    expected = numpy_actions(policy.model, stacked, cfg["policy"]["own_size"], ("mean", "sum"))
    np.testing.assert_allclose(_stack(policy(obs), env.possible_agents), expected, atol=1e-5)
    # the oracle with the other pooling differs: the test can tell which pools the network uses
    assert not np.allclose(expected, numpy_actions(policy.model, stacked, cfg["policy"]["own_size"]), atol=1e-3)


def test_a_sum_pool_grows_with_the_neighbours_and_a_mean_does_not():
    space = ObservationLayout(6).space()
    extractor = SetFeaturesExtractor(space, own_size=4, embed=[5], pooling=["mean", "sum"])
    slot = torch.zeros(NEIGHBOR.size)
    slot[NEIGHBOR.rel_position] = torch.tensor([0.4, -0.3])
    slot[NEIGHBOR.distance] = 0.2
    slot[NEIGHBOR.present] = 1.0
    obs = torch.zeros((6, space.shape[0]))
    for k in range(6):  # row k: k + 1 copies of the same neighbour
        obs[k, 4 : 4 + (k + 1) * NEIGHBOR.size] = slot.repeat(k + 1)
    with torch.no_grad():
        features = extractor(obs)
        one = extractor.phi(slot[extractor.encoded])
    mean, total = features[:, 4:9].numpy(), features[:, 9:].numpy()
    np.testing.assert_allclose(mean, np.tile(one.numpy(), (6, 1)), atol=1e-6)
    np.testing.assert_allclose(total, np.arange(1, 7)[:, None] * one.numpy(), atol=1e-5)


def test_pooling_must_name_known_pools():
    space = ObservationLayout(3).space()
    for bad in (["median"], [], ["mean", "mean"], "mean", [1]):
        with pytest.raises(ValueError, match="pooling"):
            SetFeaturesExtractor(space, own_size=4, embed=[4], pooling=bad)


def test_a_sized_warm_start_clones_the_expert_at_every_size(sum_run):
    from training.core.seeds import demo_seed_base
    from training.sb3.imitation import collect_sized_demonstrations, pad_slots

    bc = json.loads((sum_run / "bc.json").read_text())
    assert bc["sizes"] == [3, 5] and bc["episodes"] == 2
    assert bc["val_loss_after"] < bc["val_loss_before"]  # the cloning learned from the demonstrations
    cfg = json.loads((sum_run / "config.json").read_text())
    base = demo_seed_base(0)
    assert cfg["training_seeds"]["demonstrations"] == [base, base + 3]  # 2 episodes per size, consecutive
    # each group's first rows are its own env's reset observations, padded as MixedSizeVecEnv pads them
    config = make_config(n_bars=5, max_cycles=30)
    configs = [sized_config(config, n, 4) for n in (3, 5)]
    groups = collect_sized_demonstrations(configs, 1, base)
    venv = MixedSizeVecEnv(config, [3, 5], n_envs=1, seed=0)
    for g, (group, n) in enumerate(zip(groups, (3, 5))):
        env = barswarm_v0.parallel_env(config=configs[g])
        obs, _ = env.reset(seed=base + g)
        first = pad_slots(group.demos.obs[:n], venv.observation_space.shape[0])
        np.testing.assert_array_equal(first, pad_slots(_stack(obs, env.possible_agents), first.shape[1]))
        assert first.shape[1] == venv.observation_space.shape[0]
        assert len(group.demos) == n * configs[g].max_cycles and group.max_cycles == configs[g].max_cycles
    venv.close()


def test_permuting_present_slots_and_padding_leave_the_action_unchanged(set_run):
    env = barswarm_v0.parallel_env(n_bars=10, max_cycles=30)
    assert_slot_order_and_padding_do_not_matter(load_policy(set_run, env=env, all_slots=True), env, seed=9002)


def assert_slot_order_and_padding_do_not_matter(policy, env, seed: int) -> None:
    """``policy``'s actions on ``env``'s first observations (reset with ``seed``) do not change when each bar's
    present slots are permuted, nor when six absent (all-zero) slots are interleaved at random places."""
    layout = env.unwrapped.obs_layout
    obs, _ = env.reset(seed=seed)
    stacked = _stack(obs, env.possible_agents)
    base = policy.act(stacked)
    rng = np.random.default_rng(seed)
    block = layout.neighbor_block(stacked)
    permuted = stacked.copy()
    for r in range(len(stacked)):
        permuted[r, layout.neighbors] = block[r, rng.permutation(layout.n_slots)].ravel()
    assert not np.array_equal(permuted, stacked)
    np.testing.assert_allclose(policy.act(permuted), base, atol=1e-6)
    wide = ObservationLayout(layout.n_slots + 6)
    padded = np.zeros((len(stacked), wide.size), dtype=np.float32)
    padded[:, wide.own_velocity] = stacked[:, layout.own_velocity]
    padded[:, wide.own_half_length] = stacked[:, layout.own_half_length]
    for r in range(len(stacked)):
        places = np.sort(rng.choice(wide.n_slots, layout.n_slots, replace=False))
        slots = np.zeros((wide.n_slots, NEIGHBOR.size), dtype=np.float32)
        slots[places] = block[r]
        padded[r, wide.neighbors] = slots.ravel()
    np.testing.assert_allclose(policy.act(padded), base, atol=1e-6)


def test_no_present_neighbour_pools_to_zero():
    space = ObservationLayout(5).space()
    extractor = SetFeaturesExtractor(space, own_size=4, embed=[8, 6])
    obs = torch.zeros((2, space.shape[0]))
    obs[:, :4] = torch.tensor([0.1, -0.2, 0.3, 0.33])
    obs[1, 4:10] = 5.0  # garbage in an absent slot (present = 0) is ignored as well
    with torch.no_grad():
        features = extractor(obs)
    assert features.shape == (2, 4 + 2 * 6) and torch.isfinite(features).all()
    np.testing.assert_array_equal(features[:, 4:].numpy(), 0.0)
    np.testing.assert_allclose(features[:, :4].numpy(), obs[:, :4].numpy())
    with pytest.raises(ValueError, match="whole slots"):
        extractor(torch.zeros((1, space.shape[0] + 1)))
    with pytest.raises(ValueError, match="embed"):
        SetFeaturesExtractor(space, own_size=4, embed=[])


def test_layout_check_compares_blocks_not_sizes(set_run, tmp_path):
    import shutil

    unicycle = barswarm_v0.parallel_env(n_bars=5, embodiment="unicycle")  # own block of 12, not 4
    with pytest.raises(LayoutMismatchError, match="own_size trained 4, env 12") as info:
        load_policy(set_run, env=unicycle)
    assert "\n" not in str(info.value)
    tampered = tmp_path / "run"
    shutil.copytree(set_run, tampered)
    cfg = json.loads((tampered / "config.json").read_text())
    cfg["observation"]["slot_fields"]["distance"] = [5, 6]  # a model that read another slot layout
    (tampered / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(LayoutMismatchError, match="slot_fields"):
        load_policy(tampered, env=barswarm_v0.parallel_env(n_bars=10))


def test_an_mlp_still_needs_its_own_slot_count(tmp_path):
    """Only the set policy is slot-count free: the default MLP keeps the exact-size check."""
    from training import PRETRAINED_MLP_DIR

    with pytest.raises(LayoutMismatchError, match="expects observations of size 67"):
        load_policy(PRETRAINED_MLP_DIR, env=barswarm_v0.parallel_env(**sized_kwargs(30)))


# ------------------------------------------------------------- varied sizes
SMALL = {"n_bars": 5, "max_cycles": 12}


def test_mixed_vec_env_is_its_groups_side_by_side_padded():
    config = make_config(**SMALL)
    venv = MixedSizeVecEnv(config, [3, 5], n_envs=2, seed=7)
    assert venv.num_envs == 2 * 3 + 2 * 5 and venv.obs_layout.n_slots == 4
    assert venv.observation_space == ObservationLayout(4).space()
    groups = [
        BarSwarmVecEnv(n_envs=2, seed=7 + g * GROUP_SEED_STRIDE, config=sized_config(config, n, 4))
        for g, n in enumerate([3, 5])
    ]
    assert groups[0].obs_layout.n_slots == 2  # 3 bars: two neighbours, padded to four slots
    rng = np.random.default_rng(0)
    obs = venv.reset()
    expected = [g.reset() for g in groups]
    rows = [slice(0, 6), slice(6, 16)]
    for _step in range(2 * max(c.max_cycles for c in venv.configs) + 1):
        for g, r in enumerate(rows):
            width = expected[g].shape[1]
            np.testing.assert_array_equal(obs[r, :width], expected[g])
            np.testing.assert_array_equal(obs[r, width:], 0.0)
        actions = rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        for g, r in enumerate(rows):
            o, rw, d, inf = groups[g].step(actions[r])
            expected[g] = o
            np.testing.assert_array_equal(rewards[r], rw)
            np.testing.assert_array_equal(dones[r], d)
            for mine, theirs in zip(infos[r], inf):
                if "terminal_observation" in theirs:
                    t = mine["terminal_observation"]
                    assert t.shape == (venv.obs_layout.size,)
                    np.testing.assert_array_equal(
                        t[: len(theirs["terminal_observation"])], theirs["terminal_observation"]
                    )
                    assert mine["TimeLimit.truncated"] and "episode" in mine
    assert dones.dtype == bool and rewards.dtype == np.float32
    first, last = venv.seeds_used
    assert first == 7 and last >= 7 + GROUP_SEED_STRIDE  # both groups' streams, disjoint
    venv.close()


def test_mixed_vec_env_scales_spawn_and_episode_length():
    config = make_config(n_bars=10)
    venv = MixedSizeVecEnv(config, [10, 40], n_envs=1, seed=0)
    small, large = venv.configs
    assert small.spawn_size == pytest.approx(config.spawn_size) and small.max_cycles == config.max_cycles
    assert large.spawn_size == pytest.approx(2 * config.spawn_size)  # sqrt(40 / 10): same bars per m^2
    assert large.max_cycles == 2 * config.max_cycles and large.observed_neighbors == 39
    venv.close()


def test_size_reward_pairs_rescales_each_groups_potential_reward():
    """size_reward="pairs": every group's rewards are those of the "same" env times n(n-1)/(N(N-1))."""
    config = make_config(**SMALL, collision_penalty=0.0)  # no contacts paid: rewards are the potential drop alone
    same = MixedSizeVecEnv(config, [3, 8], n_envs=1, seed=0)
    pairs = MixedSizeVecEnv(config, [3, 8], n_envs=1, seed=0, size_reward="pairs")
    assert [c.reward_scale for c in pairs.configs] == pytest.approx([5 * 4 / (3 * 2), 5 * 4 / (8 * 7)])
    factor = np.repeat([5 * 4 / (3 * 2), 5 * 4 / (8 * 7)], [3, 8])
    same.reset(), pairs.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):  # through one auto-reset (max_cycles 12)
        actions = rng.uniform(-1, 1, (11, 3))
        obs_s, rew_s, done_s, _ = same.step(actions)
        obs_p, rew_p, done_p, _ = pairs.step(actions)
        np.testing.assert_array_equal(obs_p, obs_s)
        np.testing.assert_array_equal(done_p, done_s)
        np.testing.assert_allclose(rew_p, rew_s * factor, rtol=1e-5, atol=1e-7)
    assert np.abs(rew_s).max() > 0
    with pytest.raises(ValueError, match="size_reward='area' is invalid"):
        MixedSizeVecEnv(config, [3], size_reward="area")
    same.close(), pairs.close()


def test_mixed_vec_env_vecenv_contract_and_ppo():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan

    venv = MixedSizeVecEnv(make_config(**SMALL), [3, 5], n_envs=2, seed=0)
    assert venv.get_attr("render_mode") == [None] * 16
    assert venv.get_attr("possible_agents", indices=[7])[0] == [f"bar_{k}" for k in range(5)]
    venv.set_attr("tag", "x", indices=[7])
    assert venv.get_attr("tag", indices=[6]) == ["x"] and not hasattr(venv.groups[1].envs[1], "tag")
    venv.reset()
    metrics = venv.env_method("swarm_metrics", indices=[0, 1, 6, 11])
    assert metrics[0] is metrics[1] and metrics[2] is not metrics[3]
    assert venv.env_is_wrapped(object) == [False] * 16
    with pytest.raises(ValueError, match=r"expected \(16, 3\)"):
        venv.step(np.zeros((5, 3)))
    checked = VecCheckNan(venv, raise_exception=True)
    checked.reset()
    for _ in range(15):
        checked.step(np.random.default_rng(1).uniform(-1, 1, (16, 3)))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, device="cpu", seed=0)
    model.learn(16 * 16 * 2)
    assert model.num_timesteps >= 16 * 16 * 2
    venv.close()


@pytest.mark.parametrize(
    "sizes, message",
    [([], "at least one"), ([3, 3], "at most once"), ([1], "int >= 2")],
)
def test_mixed_vec_env_refuses_bad_sizes(sizes, message):
    with pytest.raises(ValueError, match=message):
        MixedSizeVecEnv(make_config(**SMALL), sizes)


# ------------------------------------------------------------------- CLI
def test_set_run_records_what_load_policy_rebuilds(set_run):
    cfg = json.loads((set_run / "config.json").read_text())
    assert cfg["policy"] == {"kind": "set", "own_size": 4, "embed": [8, 8], "pooling": ["mean", "max"]}
    assert cfg["sizes"] == [3, 5] and cfg["normalize_obs"] is False
    assert cfg["observation"]["slot_size"] == NEIGHBOR.size
    assert cfg["observation"]["slot_fields"]["present"] == [NEIGHBOR.present.start, NEIGHBOR.present.stop]
    ((lo, hi),) = cfg["training_seeds"]["rollouts"]
    assert lo >= 1_000_000 and hi > lo
    pk = cfg["hyperparameters"]["policy_kwargs"]
    assert pk["features_extractor_class"] == "SetFeaturesExtractor" and pk["net_arch"] == [16, 16]


def test_observation_record_is_the_vec_envs_for_set_and_unchanged_for_mlp():
    from training.core import run_plan
    from training.sb3.setup import observation_record

    config = make_config(**SMALL)
    venv = MixedSizeVecEnv(config, [3, 5, 7], n_envs=1, seed=0)
    assert observation_record(venv.observation_space, config, "mlp") == run_plan.observation_record(config)
    record = observation_record(venv.observation_space, config, "set")
    assert record["n_slots"] == 6 and record["size"] == ObservationLayout(6).size  # padded to the 7-bar swarm
    assert record["own_size"] == 4 and record["slot_size"] == NEIGHBOR.size
    venv.close()


def test_the_command_line_has_the_set_options_with_help():
    from training.sb3.train_args import build_parser, parse_args

    args, given = parse_args(["--policy", "set", "--set-embed", "8", "4", "--sizes", "3", "5"])
    assert (args.policy, args.set_embed, args.sizes) == ("set", [8, 4], [3, 5])
    assert given == {"policy", "set_embed", "sizes"}
    text = " ".join(build_parser().format_help().split())
    assert "observations are not normalised): mlp, set (default: mlp)" in text
    assert "--set-embed UNITS [UNITS ...]" in text and "--sizes N [N ...]" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "deep"], "--policy"),
        (["--sizes", "3", "5"], "--sizes needs --policy set"),
        (["--policy", "set", "--sizes", "3", "3"], "--sizes 3 3 is invalid"),
        (["--policy", "set", "--set-embed", "0"], "--set-embed 0 is invalid"),
        (["--policy", "set", "--sizes", "3", "5", "--size-reward", "area"], "--size-reward 'area' is invalid"),
        (["--policy", "set", "--size-reward", "pairs"], "--size-reward pairs needs --sizes"),
        (["--policy", "set", "--set-pool", "median"], "--set-pool median is invalid"),
        (["--policy", "set", "--set-pool", "sum", "--set-pool", "sum"], "--set-pool sum sum is invalid"),
        (
            ["--policy", "set", "--scenario", "orchard_aggregate", "--bc-warmstart", "2", "--dagger-rounds", "1"],
            "--dagger-crowd=0.5 is invalid with scenario 'orchard_aggregate'",
        ),
        (["--policy", "set", "--scenario", "orchard_aggregate", "--sizes", "3", "5"], "its observation block(s)"),
        (["--policy", "set", "--sizes", "3", "100000"], "size 100000: n_bars=100000 with topology='complete' is too"),
        (["--policy", "set", "--sizes", "3", "5", "--env", "observed_neighbors=1"], "observed_neighbors=... and --s"),
    ],
)
def test_cli_misuse_is_one_line(args, message, tmp_path, capsys):
    proc = run_train(*args, "--out", str(tmp_path / "run"), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("observed_trunks", [4, 7])
def test_a_set_policy_refuses_an_env_with_a_scenario_block(observed_trunks, tmp_path, capsys):
    """With 7 trunk slots (35 entries) the trunks would pass for 5 neighbour slots: the blocks are compared by name."""
    from baselines.evaluate import main as eval_main
    from training import PRETRAINED_SET_DIR

    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", observed_trunks=observed_trunks)
    with pytest.raises(LayoutMismatchError, match=r"scenario observation blocks none but .* gives \{'trunks': "):
        load_policy(PRETRAINED_SET_DIR, env=env)
    argv = ["--policies", "pretrained_set", "--scenario", "orchard_aggregate", "--episodes", "1", "--no-progress"]
    argv += ["--env", f"observed_trunks={observed_trunks}", "--env", "max_cycles=5", "--out", str(tmp_path / "o")]
    assert eval_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "scenario observation blocks" in err and not (tmp_path / "o").exists()


def test_the_run_record_names_the_scenario_blocks():
    from training.core import run_plan

    assert run_plan.observation_record(make_config(scenario="orchard_transit"))["scenario_blocks"] == {
        "trunks": 20,
        "goal": 2,
        "row_direction": 2,
    }
    assert run_plan.observation_record(make_config(n_bars=3))["scenario_blocks"] == {}


def test_bench_adapter_has_a_varied_size_row(tmp_path):
    require("supersuit")
    out = tmp_path / "adapter.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_adapter", "--n-envs", "2", "--n-bars", "3", "--n-steps", "8"]
    cmd += ["--repeats", "1", "--n-workers", "0", "--sizes", "3,4", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    rows = {r["route"]: r for r in json.loads(out.read_text())["rows"]}
    assert rows["varied sizes 3,4"]["slots"] == 2 * 3 + 2 * 4 and rows["varied sizes 3,4"]["agent_steps_per_s"] > 0
    assert rows["native, 0 workers"]["slots"] == 6  # the native row is still the fixed-size adapter


def test_a_set_run_resumes_from_its_checkpoint(tmp_path):
    """Resuming rebuilds the set extractor from config.json and its reward-only statistics (no obs statistics)."""
    out = tmp_path / "run"
    base = list(TINY)
    del base[base.index("--sizes") : base.index("--sizes") + 3]  # one size: --resume is refused with --sizes
    base[base.index("--checkpoint-freq") + 1] = "200"
    proc = _train(*base, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    proc = _train("--resume", "--total-timesteps", "800", "--out", str(out), "--no-progress-bar")
    assert proc.returncode == 0, proc.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["timesteps"] >= 800 and len(cfg["segments"]) == 2 and cfg["policy"]["kind"] == "set"
    policy = load_policy(out, env=barswarm_v0.parallel_env(n_bars=7))
    assert policy.any_slots and policy.obs_normalizer is None


def test_a_run_recorded_before_set_pool_rebuilds_mean_and_max():
    from training.sb3.policy import rebuilt_policy_kwargs

    old = {"policy": {"kind": "set", "own_size": 4, "embed": [8, 8]}, "hyperparameters": {"policy_kwargs": {}}}
    assert rebuilt_policy_kwargs(old)["features_extractor_kwargs"]["pooling"] == ["mean", "max"]
    new = {**old, "policy": {**old["policy"], "pooling": ["sum"]}}
    assert rebuilt_policy_kwargs(new)["features_extractor_kwargs"]["pooling"] == ["sum"]


# ----------------------------------------------------------------- the shipped set policy
@pytest.mark.parametrize("env_kwargs", [sized_kwargs(3), {"n_bars": 10}, sized_kwargs(30)], ids=["N3", "N10", "N30"])
def test_the_shipped_set_policy_acts_at_any_size_as_its_weights_say(env_kwargs):
    from baselines.policies import make_policy
    from training import PRETRAINED_SET_DIR

    assert (PRETRAINED_SET_DIR / "model.zip").stat().st_size < 500_000
    cfg = json.loads((PRETRAINED_SET_DIR / "config.json").read_text())
    assert cfg["policy"]["kind"] == "set" and cfg["status"] == "done"
    env = barswarm_v0.parallel_env(**env_kwargs)
    policy = make_policy("pretrained_set", env)
    obs, _ = env.reset(seed=1000)
    for _ in range(5):
        stacked = _stack(obs, env.possible_agents)
        actions = _stack(policy(obs), env.possible_agents)
        own = cfg["policy"]["own_size"]
        if "gate" in cfg["policy"]:  # a gated policy (--set-gate): its oracle writes the gate out too
            from tests.training.sb3.test_gate import numpy_gated_actions

            expected, _ = numpy_gated_actions(policy, stacked, env.unwrapped.config, cfg["policy"])
            rtol = 1e-4  # float32 against the float64 oracle: closing / clearance amplifies rounding near contact
        else:
            expected, rtol = numpy_actions(policy.model, stacked, own, cfg["policy"]["pooling"]), 0.0
        np.testing.assert_allclose(actions, expected, atol=1e-5, rtol=rtol)
        assert np.abs(actions).max() > 0
        obs, *_ = env.step(dict(zip(env.possible_agents, actions)))


def test_the_shipped_set_policy_is_made_by_the_documented_command():
    from training import PRETRAINED_SET_DIR

    cfg = json.loads((PRETRAINED_SET_DIR / "config.json").read_text())
    command, out = cfg["command"].split(" --out ")
    assert command.startswith("python -m training.train --policy set")
    # it was made where it is shipped (not copied from a scratch folder), and the docs give that command whole
    assert out.split()[0] == "training/pretrained_set" == cfg["args"]["out"]
    docs = (Path(__file__).resolve().parents[3] / "docs" / "set-policy.md").read_text()
    assert f"{command} --out training/pretrained_set" in " ".join(docs.replace("\\\n", " ").split())
    dagger = sum(r["seconds"] for r in cfg.get("dagger", {}).get("rounds", []))
    # the budget: at most 30 minutes of training, in CPU time where the record has it (the wall time on a shared
    # machine counts the other jobs' load too): the whole process's (``cpu_seconds``, measured around it) or the
    # imitation phases' own (``bc.json`` and ``dagger.json``), else in wall time
    seconds = cfg["wall_time_s"] + cfg["bc"]["seconds"] + dagger
    if "cpu_seconds" in cfg["bc"] and cfg.get("wall_time_s") == 0:
        seconds = cfg["bc"]["cpu_seconds"] + cfg.get("dagger", {}).get("cpu_seconds", 0)
    seconds = cfg.get("cpu_seconds", seconds)
    assert 0 < seconds <= 30 * 60
