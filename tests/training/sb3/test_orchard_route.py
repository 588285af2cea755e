"""The DAgger route on the orchard: the set policy reads the trunk block, the labels are the orchard expert's.

Oracles: the orchard expert (``baselines.experts``' choice for the orchards) recomputed on each
stored observation alone (one row: the expert is decentralised), the set extractor's features
written out in numpy from its weights (the trunks encoded and pooled like the neighbours), and
the layout check of ``load_policy`` on an env without the block.
"""

import json

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from barswarm_env.observations import NEIGHBOR  # noqa: E402
from barswarm_env.scenarios.orchard.scenario import TRUNK  # noqa: E402
from baselines.orchard_expert import OrchardExpertPolicy  # noqa: E402
from baselines.policies import make_policy  # noqa: E402
from tests.support.hang import run_module  # noqa: E402
from training import load_policy  # noqa: E402
from training.core.layout import LayoutMismatchError  # noqa: E402
from training.core.seeds import train_seed_base  # noqa: E402
from training.sb3.dagger import DaggerOptions, collect_round, dagger_seed_base  # noqa: E402
from training.sb3.pair_features import INVERSE_CLEARANCE_FLOOR  # noqa: E402
from training.sb3.train import demonstration_configs  # noqa: E402
from training.sb3.train_args import TrainArgs, validate  # noqa: E402

#: A transit whose bars spawn next to the first trees (a short west headland), so that trunks are observed at once.
TRANSIT = ["max_cycles=25", "headland=1.5"]
PAIR = ["clearance", "inverse_clearance"]


def tiny_args(**extra) -> TrainArgs:
    return TrainArgs(
        policy="set", scenario="orchard_transit", n_bars=4, env=TRANSIT, n_envs=1, n_steps=16, batch_size=64,
        set_embed=[8], set_pool=["mean", "max", "sum"], set_pair=PAIR, net_arch=[8], progress_bar=False, **extra,
    )  # fmt: skip


@pytest.fixture(scope="module")
def model_and_config():
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    from training.sb3.setup import algo_kwargs, make_vec_env

    torch.set_num_threads(1)
    args = tiny_args()
    config = validate(args)
    set_random_seed(0)
    model = PPO("MlpPolicy", make_vec_env(args, config, train_seed_base(0)), device="cpu", **algo_kwargs(args))
    (config,) = demonstration_configs(args, config)
    return model, config


def test_every_label_is_the_orchard_experts_action_on_its_stored_observation(model_and_config):
    model, config = model_and_config
    options = DaggerOptions(rounds=1, episodes=2, beta=0.5, crowd=1.0)
    (visits,) = collect_round(model, [config], options, 1, dagger_seed_base(0))
    env = barswarm_v0.parallel_env(config=config)
    expert = make_policy("expert", env)
    assert isinstance(expert, OrchardExpertPolicy)  # the orchard's expert, not the paper's law
    obs = visits.group.demos.obs
    recomputed = np.stack([expert({"any": row})["any"] for row in obs])  # one row alone
    np.testing.assert_allclose(visits.group.demos.actions, recomputed, rtol=0, atol=1e-6)
    assert len(obs) == options.episodes * config.max_cycles * config.n_bars
    trunks = obs[:, env.unwrapped.scenario_slices["trunks"]].reshape(len(obs), -1, TRUNK.size)
    assert (trunks[..., TRUNK.present] > 0.5).any(axis=(1, 2)).mean() > 0.2  # the labels cover states near trunks
    assert 0.3 < visits.by_expert.mean() < 0.7  # beta_1 = 0.5: both the expert's and the learner's actions ran


def numpy_features(extractor, obs: np.ndarray, slices: dict) -> np.ndarray:
    """``[own, neighbour pools, goal, row_direction, trunk pools]`` written out from the extractor's weights."""
    sd = {k: v.detach().numpy().astype(np.float64) for k, v in extractor.state_dict().items()}
    obs = np.asarray(obs, dtype=np.float64)
    own = extractor.own_size
    slots = obs[:, own : slices["trunks"].start].reshape(len(obs), -1, NEIGHBOR.size)
    trunks = obs[:, slices["trunks"]].reshape(len(obs), -1, TRUNK.size)

    def encode(x, prefix):
        i = 0
        while f"{prefix}.{2 * i}.weight" in sd:
            x = np.maximum(0.0, x @ sd[f"{prefix}.{2 * i}.weight"].T + sd[f"{prefix}.{2 * i}.bias"])
            i += 1
        return x

    def pools(h, present):
        out = {name: np.zeros((len(obs), h.shape[-1])) for name in ("mean", "max", "sum")}
        for r in range(len(obs)):
            if present[r].any():
                for name, f in (("mean", np.mean), ("max", np.max), ("sum", np.sum)):
                    out[name][r] = f(h[r, present[r]], axis=0)
        return [out[name] for name in extractor.pooling]

    r = extractor.contact_radius
    d = slots[..., NEIGHBOR.distance]
    fields = [NEIGHBOR.rel_position, NEIGHBOR.rel_orientation, NEIGHBOR.distance, NEIGHBOR.half_length]
    c = d - 2 * r  # a neighbour's clearance: two bar bodies
    x = np.concatenate([slots[..., f] for f in fields] + [c, 1 / np.maximum(c, INVERSE_CLEARANCE_FLOOR)], -1)
    g = trunks[..., TRUNK.distance] - r  # a trunk's clearance: its surface is in the distance, one bar body
    y = [trunks[..., TRUNK.rel_position], trunks[..., TRUNK.radius], trunks[..., TRUNK.distance]]
    y = np.concatenate(y + [g, 1 / np.maximum(g, INVERSE_CLEARANCE_FLOOR)], -1)
    return np.concatenate(
        [obs[:, :own], *pools(encode(x, "phi"), slots[..., NEIGHBOR.present][..., 0] > 0.5)]
        + [obs[:, slices["goal"]], obs[:, slices["row_direction"]]]
        + pools(encode(y, "tail.phi"), trunks[..., TRUNK.present][..., 0] > 0.5),
        axis=1,
    )


def trunk_rows(env, seed: int = 9001, steps: int = 5) -> np.ndarray:
    """The expert's first ``steps`` observations (rows), with three of the trunk slots filled at random, one absent."""
    expert, (obs, _) = make_policy("expert", env), env.reset(seed=seed)
    rows = []
    for _ in range(steps):
        rows.append(np.stack([obs[a] for a in env.possible_agents]))
        obs, *_ = env.step(expert(obs))
    rows = np.concatenate(rows)
    cols = env.unwrapped.scenario_slices["trunks"]
    rng = np.random.default_rng(seed)
    trunks = np.zeros((len(rows), (cols.stop - cols.start) // TRUNK.size, TRUNK.size), dtype=rows.dtype)
    trunks[:, :3, TRUNK.rel_position] = rng.uniform(-1.0, 1.0, (len(rows), 3, 2))
    trunks[:, :3, TRUNK.radius] = env.unwrapped.config.trunk_radius
    trunks[:, :3, TRUNK.distance] = rng.uniform(0.02, 0.9, (len(rows), 3, 1))
    trunks[:, :3, TRUNK.present] = 1.0
    rows[:, cols] = trunks.reshape(len(rows), -1)
    return rows


def test_the_set_extractor_reads_the_trunk_block_as_its_weights_say(model_and_config):
    model, config = model_and_config
    env = barswarm_v0.parallel_env(config=config)
    rows = trunk_rows(env)
    extractor = model.policy.features_extractor
    with torch.no_grad():
        features = extractor(torch.as_tensor(rows)).numpy()
    np.testing.assert_allclose(features, numpy_features(extractor, rows, env.unwrapped.scenario_slices), atol=1e-5)


def test_permuting_present_trunks_leaves_the_action_unchanged_and_moving_one_does_not(model_and_config):
    from training.sb3.set_policy import predict_any_slots

    model, config = model_and_config
    env = barswarm_v0.parallel_env(config=config)
    rows = trunk_rows(env)
    cols = env.unwrapped.scenario_slices["trunks"]
    trunks = rows[:, cols].reshape(len(rows), -1, TRUNK.size)
    swapped, moved = rows.copy(), rows.copy()
    swapped[:, cols] = trunks[:, ::-1].reshape(len(rows), -1)  # every slot reversed (present and absent)
    shifted = trunks.copy()
    shifted[:, 0, TRUNK.rel_position] += 0.3  # the nearest trunk elsewhere
    moved[:, cols] = shifted.reshape(len(rows), -1)
    base = predict_any_slots(model, rows)
    np.testing.assert_allclose(predict_any_slots(model, swapped), base, atol=1e-6)
    assert np.abs(predict_any_slots(model, moved) - base).max() > 1e-4  # the block is read, not ignored


def test_the_route_runs_end_to_end_and_loads_onto_the_orchard_only(tmp_path):
    run = tmp_path / "run"
    argv = ["--policy", "set", "--scenario", "orchard_transit", "--n-bars", "4", "--set-embed", "8", "--net-arch", "8"]
    argv += ["--set-pair", "clearance", "--set-pair", "inverse_clearance", "--n-envs", "1"]
    argv += ["--bc-warmstart", "2", "--bc-epochs", "1", "--dagger-rounds", "1", "--dagger-episodes", "2"]
    argv += ["--dagger-crowd", "1", "--total-timesteps", "0", "--no-progress-bar", "--out", str(run)]
    for item in TRANSIT:
        argv += ["--env", item]
    proc = run_module("training.train", *argv)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((run / "config.json").read_text())
    assert record["observation"]["scenario_blocks"] == {"trunks": 20, "goal": 2, "row_direction": 2}
    assert record["observation"]["n_slots"] == 3 and record["dagger"]["rounds"][0]["new_samples"] == 2 * 25 * 4
    env = barswarm_v0.parallel_env(scenario="orchard_transit", n_bars=7, max_cycles=5)  # another slot count
    obs, _ = env.reset(seed=9001)
    actions = load_policy(run, env=env)(obs)
    assert set(actions) == set(env.agents) and all(np.isfinite(a).all() for a in actions.values())
    with pytest.raises(LayoutMismatchError, match="scenario observation blocks"):
        load_policy(run, env=barswarm_v0.parallel_env(n_bars=4))
    with pytest.raises(LayoutMismatchError, match="scenario observation blocks"):
        load_policy(run, env=barswarm_v0.parallel_env(scenario="orchard_aggregate", n_bars=4))
