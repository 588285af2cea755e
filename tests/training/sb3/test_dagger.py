"""DAgger (training.sb3.dagger): expert labels on the learner's own states, aggregated over rounds.

Oracles: the expert recomputed on each stored observation alone (one row, one agent: the
expert is decentralised), a replay of the env from the same seed executing the learner's
actions, a second model trained one round fewer, and sizes counted from the rollouts' shapes.
"""

import json

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from baselines.policies import make_policy  # noqa: E402
from tests.support.hang import run_module  # noqa: E402
from training import load_policy  # noqa: E402
from training.core.seeds import TRAIN_SEED_BLOCK, demo_seed_base, train_seed_base  # noqa: E402
from training.sb3.dagger import (  # noqa: E402
    DaggerOptions,
    collect_round,
    dagger_seed_base,
    learner_actor,
    rollout_configs,
    run_dagger,
)
from training.sb3.imitation import collect_sized_demonstrations, warm_start_groups  # noqa: E402
from training.sb3.train import demonstration_configs  # noqa: E402
from training.sb3.train_args import TrainArgs, validate  # noqa: E402

SIZES = [3, 4]
BC = {"epochs": 2, "batch_size": 64, "value_epochs": 1, "seed": 0}


def tiny_args(**extra) -> TrainArgs:
    return TrainArgs(
        policy="set", sizes=SIZES, n_bars=4, env=["max_cycles=20"], n_envs=1, n_steps=16, batch_size=64,
        set_embed=[8], net_arch=[8], progress_bar=False, **extra,
    )  # fmt: skip


def tiny_model(args: TrainArgs):
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    from training.sb3.setup import algo_kwargs, make_vec_env

    config = validate(args)
    set_random_seed(0)
    model = PPO("MlpPolicy", make_vec_env(args, config, train_seed_base(0)), device="cpu", **algo_kwargs(args))
    return model, demonstration_configs(args, config)


@pytest.fixture(scope="module")
def model_and_configs():
    torch.set_num_threads(1)
    return tiny_model(tiny_args())


def expert_of(config):
    return make_policy("expert", barswarm_v0.parallel_env(config=config))


def test_every_label_is_the_experts_action_on_its_stored_observation(model_and_configs):
    model, configs = model_and_configs
    options = DaggerOptions(rounds=1, episodes=2, beta=0.5, crowd=0.5)
    visits = collect_round(model, configs, options, 1, dagger_seed_base(0))
    envs = rollout_configs(configs, options)
    assert [c.n_bars for c in envs] == SIZES * 2
    assert [c.spawn_size for c in envs[2:]] == pytest.approx([0.5 * c.spawn_size for c in configs])
    for config, v in zip(envs, visits):
        expert = expert_of(config)
        recomputed = np.stack([expert({"any": row})["any"] for row in v.group.demos.obs])  # one row alone
        np.testing.assert_allclose(v.group.demos.actions, recomputed, rtol=0, atol=1e-6)
        assert len(v.group.demos) == options.episodes * config.max_cycles * config.n_bars
    by_expert = np.concatenate([v.by_expert for v in visits])
    assert 0.3 < by_expert.mean() < 0.7  # beta_1 = 0.5: both the expert's and the learner's actions ran


def test_thinned_rollouts_keep_at_most_max_rows_per_episode_each_labelled_and_aligned(model_and_configs):
    model, configs = model_and_configs
    options, max_rows = DaggerOptions(rounds=1, episodes=2, beta=0.5, crowd=1.0), 25
    seed = dagger_seed_base(0)
    full = collect_round(model, configs, options, 1, seed)
    thinned = collect_round(model, configs, options, 1, seed, max_rows)
    for config, f, t in zip(configs, full, thinned):
        demos, whole = t.group.demos, f.group.demos
        assert demos.seeds == whole.seeds and not t.group.whole_episodes and f.group.whole_episodes
        for e in range(options.episodes):  # max_rows of every episode, each an unchanged row of the full rollout
            rows = np.flatnonzero(whole.episode == e)
            assert len(rows) > max_rows and np.count_nonzero(demos.episode == e) == max_rows
        keep = whole.thin_mask(max_rows)
        np.testing.assert_array_equal(demos.obs, whole.obs[keep])  # the same rollout (same seeds), in its row order
        np.testing.assert_array_equal(t.executed, f.executed[keep])
        np.testing.assert_array_equal(t.by_expert, f.by_expert[keep])
        expert = expert_of(config)
        recomputed = np.stack([expert({"any": row})["any"] for row in demos.obs])
        np.testing.assert_allclose(demos.actions, recomputed, rtol=0, atol=1e-6)


def test_thinning_draws_distinct_rows_per_episode_and_keeps_short_episodes_whole():
    from training.sb3.imitation import Demonstrations

    episode = np.repeat([0, 1, 2], [10, 3, 10])
    demos = Demonstrations(
        np.arange(23, dtype=np.float32)[:, None], np.zeros((23, 3), np.float32), np.zeros(23, np.float32), episode,
        [11, 12, 13],
    )  # fmt: skip
    thin = demos.thin(4)
    assert np.bincount(thin.episode).tolist() == [4, 3, 4]  # the 3-row episode whole
    assert np.all(np.diff(thin.obs[:, 0]) > 0)  # distinct rows, in order
    assert set(thin.obs[thin.episode == 1, 0]) == {10, 11, 12}
    np.testing.assert_array_equal(demos.thin(4).obs, thin.obs)  # seeded by the episodes' reset seeds
    assert len(demos.thin(0)) == 23 and len(demos.thin(10)) == 23
    with pytest.raises(ValueError, match="max_rows=-1"):
        demos.thin(-1)
    with pytest.raises(TypeError, match="max_rows=2.5"):
        demos.thin(2.5)


def test_thinned_demonstrations_refuse_a_critic_fit():
    torch.set_num_threads(1)
    model, configs = tiny_model(tiny_args())  # its own model: the module's is not re-fitted
    demos = collect_sized_demonstrations(configs, 2, demo_seed_base(0), max_rows=30)
    assert [len(g.demos) for g in demos] == [2 * 30, 2 * 30]
    with pytest.raises(ValueError, match="value_epochs=1 is invalid with thinned demonstrations"):
        warm_start_groups(model, demos, **BC)
    report = warm_start_groups(model, demos, **{**BC, "value_epochs": 0})
    assert report.train_samples + report.val_samples == 2 * 2 * 30


def test_a_per_size_budget_thins_only_the_sizes_it_names_to_their_own_cap():
    from training.sb3.imitation import episode_rows

    assert [episode_rows({4: 30}, n) for n in (3, 4, 5)] == [0, 30, 0] and episode_rows(7, 3) == 7
    configs = demonstration_configs(tiny_args(), validate(tiny_args()))
    assert [(c.n_bars, c.max_cycles) for c in configs] == [(3, 20), (4, 20)]
    whole = collect_sized_demonstrations(configs, 2, demo_seed_base(0))
    budget = collect_sized_demonstrations(configs, 2, demo_seed_base(0), max_rows={4: 30})
    # by hand: 2 episodes of 20 steps; 3 bars: every row, 2 x 20 x 3 = 120; 4 bars: 30 of each episode's 80
    assert [len(g.demos) for g in whole] == [120, 160] and [len(g.demos) for g in budget] == [120, 60]
    assert np.bincount(budget[1].demos.episode).tolist() == [30, 30]
    assert budget[0].whole_episodes and not budget[1].whole_episodes
    np.testing.assert_array_equal(budget[0].demos.obs, whole[0].demos.obs)
    keep = whole[1].demos.thin_mask(30)  # the flat cap's rows of the same episodes
    np.testing.assert_array_equal(budget[1].demos.obs, whole[1].demos.obs[keep])
    np.testing.assert_array_equal(budget[1].demos.actions, whole[1].demos.actions[keep])


def test_a_per_size_budget_thins_a_dagger_round_and_its_crowded_copies_with_the_experts_labels(model_and_configs):
    model, configs = model_and_configs
    options = DaggerOptions(rounds=1, episodes=2, beta=0.5, crowd=0.5)
    seed = dagger_seed_base(0)
    full = collect_round(model, configs, options, 1, seed)
    thinned = collect_round(model, configs, options, 1, seed, {4: 25})
    envs = rollout_configs(configs, options)
    assert [c.n_bars for c in envs] == [3, 4, 3, 4]  # the training envs, then their crowded copies
    for config, f, t in zip(envs, full, thinned):
        demos, whole = t.group.demos, f.group.demos
        counts = np.bincount(demos.episode).tolist()
        # by hand: 20 steps x 3 bars = 60 rows per episode, whole; 4 bars: 25 of the 80
        assert counts == ([25, 25] if config.n_bars == 4 else [60, 60])
        keep = whole.thin_mask(25 if config.n_bars == 4 else 0)
        np.testing.assert_array_equal(demos.obs, whole.obs[keep])  # the same rollout, its rows in order
        np.testing.assert_array_equal(t.executed, f.executed[keep])
        np.testing.assert_array_equal(t.by_expert, f.by_expert[keep])
        expert = expert_of(config)
        recomputed = np.stack([expert({"any": row})["any"] for row in demos.obs])
        np.testing.assert_allclose(demos.actions, recomputed, rtol=0, atol=1e-6)


def test_the_row_budget_of_the_command_line_reaches_the_dagger_rounds(tmp_path):
    from training.sb3.train_args import row_budget

    assert row_budget(TrainArgs(sizes=[3, 4], bc_size_rows=["4=25"], bc_value_epochs=0)) == {4: 25}
    assert row_budget(TrainArgs(bc_max_rows=12)) == 12
    out = tmp_path / "run"
    proc = run_module(
        "training.train", *SIZED, "--n-bars", "4", "--env", "max_cycles=20", "--set-embed", "8", "--net-arch", "8",
        "--bc-epochs", "1", "--bc-size-rows", "4=25", "--dagger-rounds", "1", "--dagger-episodes", "2",
        "--dagger-crowd", "1", "--total-timesteps", "0", "--out", str(out), "--no-progress-bar",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    bc, dagger = json.loads((out / "bc.json").read_text()), json.loads((out / "dagger.json").read_text())
    # by hand: 2 expert episodes per size; 3 bars whole (2 x 20 x 3 = 120 rows), 4 bars 2 x 25 = 50
    assert bc["train_samples"] + bc["val_samples"] == 120 + 50
    assert dagger["rounds"][0]["new_samples"] == 120 + 50  # the learner's 2 episodes per size, thinned alike
    assert json.loads((out / "config.json").read_text())["args"]["bc_size_rows"] == ["4=25"]


def replay(config, actor, seed: int, steps: int):
    """Observations (rows: step, agent) of the env from ``reset(seed)`` executing ``actor`` on them."""
    env = barswarm_v0.parallel_env(config=config)
    obs, _ = env.reset(seed=seed)
    agents, rows = list(env.possible_agents), []
    for _ in range(steps):
        stacked = np.stack([obs[a] for a in agents])
        rows.append(stacked)
        obs, *_ = env.step(dict(zip(agents, actor(stacked).astype(np.float32))))
    return np.concatenate(rows)


def test_with_beta_zero_the_learner_acts_and_its_states_are_the_data(model_and_configs):
    model, configs = model_and_configs
    options = DaggerOptions(rounds=1, episodes=2, beta=0.0, crowd=1.0)
    seed = dagger_seed_base(0)
    visits = collect_round(model, configs, options, 1, seed)
    actor = learner_actor(model)
    for config, v in zip(configs, visits):
        demos = v.group.demos
        assert not v.by_expert.any()
        first = demos.episode == 0
        np.testing.assert_array_equal(demos.obs[first], replay(config, actor, demos.seeds[0], config.max_cycles))
        np.testing.assert_allclose(v.executed[first], actor(demos.obs[first]), rtol=0, atol=1e-6)  # batch rounding
        assert not np.allclose(v.executed, demos.actions, atol=1e-3)  # the learner is not the expert


def warm_started(args: TrainArgs, demos):
    """A tiny model (the same initial weights every call) behaviour-cloned on ``demos``: DAgger's round 0."""
    model, configs = tiny_model(args)
    warm_start_groups(model, demos, **BC)
    return model, configs


def test_round_two_rolls_out_the_policy_retrained_in_round_one_and_the_aggregate_grows():
    torch.set_num_threads(1)
    args = tiny_args()
    configs = tiny_model(args)[1]
    demos = collect_sized_demonstrations(configs, 2, demo_seed_base(0))
    options = DaggerOptions(rounds=2, episodes=2, beta=0.0, crowd=0.5)
    model, _ = warm_started(args, demos)
    report, aggregate = run_dagger(model, demos, configs, options, dagger_seed_base(0), **BC)

    # the same warm start and one round on a twin: the policy round 2 rolled out; the warm start alone: round 1's
    twin, _ = warm_started(args, demos)
    one_round = DaggerOptions(rounds=1, episodes=2, beta=0.0, crowd=0.5)
    run_dagger(twin, demos, configs, one_round, dagger_seed_base(0), **BC)
    round_zero, _ = warm_started(args, demos)
    envs = rollout_configs(configs, options)
    round_two = aggregate[len(demos) + len(envs) :]
    assert len(round_two) == len(envs)
    assert report.rounds[1]["seeds"][0] == round_two[0].demos.seeds[0]
    for config, group in zip(envs, round_two):
        first, seed, steps = group.demos.episode == 0, group.demos.seeds[0], config.max_cycles
        np.testing.assert_array_equal(group.demos.obs[first], replay(config, learner_actor(twin), seed, steps))
        assert not np.array_equal(group.demos.obs[first], replay(config, learner_actor(round_zero), seed, steps))

    total = sum(len(g.demos) for g in demos)
    per_round = sum(options.episodes * c.max_cycles * c.n_bars for c in envs)
    for r in report.rounds:
        assert r["new_samples"] == per_round
        total += per_round
        upto = aggregate[: len(demos) + r["round"] * len(envs)]
        assert r["total_samples"] == total == sum(len(g.demos) for g in upto)
        assert r["val_loss_after"] >= 0 and r["val_samples"] > 0
    seeds = [s for g in aggregate[len(demos) :] for s in g.demos.seeds]
    assert len(set(seeds)) == len(seeds) and report.seeds == [min(seeds), max(seeds)]
    assert TRAIN_SEED_BLOCK // 2 <= min(seeds) and max(seeds) < train_seed_base(0)  # training seeds, not held out


TINY_CLI = [
    *("--policy", "set", "--sizes", "3", "4", "--n-bars", "4", "--env", "max_cycles=20"),
    *("--n-envs", "1", "--n-steps", "16", "--batch-size", "64", "--n-epochs", "1", "--set-embed", "8"),
    *("--net-arch", "8", "--checkpoint-freq", "100000", "--eval-freq", "0", "--eval-episodes", "1"),
    *("--bc-warmstart", "2", "--bc-epochs", "2", "--no-progress-bar"),
]


def test_a_dagger_run_writes_dagger_json_then_trains_ppo_and_loads(tmp_path):
    out = tmp_path / "run"
    dagger = ("--dagger-rounds", "2", "--dagger-episodes", "2", "--dagger-beta", "0.3")
    proc = run_module("training.train", *TINY_CLI, *dagger, "--total-timesteps", "200", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "dagger.json").read_text())
    record = json.loads((out / "config.json").read_text())
    assert report["options"] == {"rounds": 2, "episodes": 2, "beta": 0.3, "crowd": DaggerOptions.crowd}
    assert [r["beta"] for r in report["rounds"]] == pytest.approx([0.3, 0.09])
    first, second = report["rounds"]
    assert second["total_samples"] == first["total_samples"] + second["new_samples"]
    for r in report["rounds"]:  # the round's time is its rollouts' plus its re-fit's (each rounded to 0.1 s)
        assert r["rollout_seconds"] + r["fit_seconds"] == pytest.approx(r["seconds"], abs=0.11)
        assert min(r["rollout_cpu_seconds"], r["fit_cpu_seconds"]) >= 0
    assert min(report["cpu_seconds"], record["bc"]["cpu_seconds"]) >= 0  # the CPU time beside the wall time
    assert record["dagger"]["rounds"] == report["rounds"]
    assert record["training_seeds"]["dagger"] == report["seeds"]
    assert record["timesteps"] >= 200 and record["status"] == "done"
    env = barswarm_v0.parallel_env(n_bars=3, max_cycles=5)
    obs, _ = env.reset(seed=1000)
    actions = load_policy(out, env=env)(obs)
    assert set(actions) == set(env.agents)


#: A valid sized imitation command line (the --bc-size-rows cases add to it; [:-2] drops --bc-value-epochs 0).
SIZED = ["--policy", "set", "--sizes", "3", "4", "--n-envs", "1", "--bc-warmstart", "2", "--bc-value-epochs", "0"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--bc-warmstart", "2", "--dagger-rounds", "-1"], "--dagger-rounds=-1 is invalid"),
        (["--dagger-rounds", "1"], "--dagger-rounds=1 needs --bc-warmstart"),
        (["--bc-warmstart", "2", "--dagger-rounds", "1", "--dagger-episodes", "1"], "--dagger-episodes=1 is invalid"),
        (["--bc-warmstart", "2", "--dagger-rounds", "1", "--dagger-beta", "1.5"], "--dagger-beta=1.5 is invalid"),
        (["--bc-warmstart", "2", "--dagger-rounds", "1", "--dagger-crowd", "0"], "--dagger-crowd=0.0 is invalid"),
        (["--bc-warmstart", "2", "--dagger-rounds", "100000", "--dagger-episodes", "2"], "seeds of the run's block"),
        (["--bc-warmstart", "2", "--bc-max-rows", "-5"], "--bc-max-rows=-5 is invalid"),
        (["--bc-warmstart", "2", "--bc-max-rows", "100"], "--bc-max-rows=100 needs --bc-value-epochs 0"),
        ([*SIZED, "--bc-size-rows", "5=100"], "--bc-size-rows='5=100' is invalid: N=5 is not one of --sizes 3 4"),
        ([*SIZED, "--bc-size-rows", "4=0"], "--bc-size-rows='4=0' is invalid: must be N=ROWS"),
        ([*SIZED, "--bc-size-rows", "4:100"], "--bc-size-rows='4:100' is invalid: must be N=ROWS"),
        ([*SIZED, "--bc-size-rows", "4=100", "--bc-size-rows", "4=50"], "N=4 is given twice"),
        ([*SIZED, "--bc-size-rows", "4=100", "--bc-max-rows", "50"], "with --bc-max-rows=50: use one of them"),
        ([*SIZED[:-2], "--bc-size-rows", "4=100"], "--bc-size-rows='4=100' needs --bc-value-epochs 0"),
        (["--bc-warmstart", "2", "--bc-size-rows", "4=100"], "N=4 is not one of --sizes (none given"),
    ],
)
def test_bad_dagger_options_are_one_line_errors(args, message, tmp_path, capsys):
    proc = run_train(*args, "--out", str(tmp_path / "run"), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "field, value, error",
    [
        ("rounds", 1.5, TypeError),
        ("episodes", True, TypeError),
        ("beta", "0.5", TypeError),
        ("rounds", -1, ValueError),
        ("beta", float("nan"), ValueError),
        ("crowd", 2.0, ValueError),
    ],
)
def test_dagger_options_name_the_bad_field(field, value, error):
    with pytest.raises(error, match=f"{field}="):
        DaggerOptions(**{field: value}).check()
