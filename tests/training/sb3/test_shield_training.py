"""SB3 with the safety filter in the loop (``--shield``): executed actions, penalty, workers, CLI and run record.

Oracles: ``SafetyFilter`` called directly on the observation each copy last returned, and a plain
parallel env stepped with its output (``step_array``); the penalty is recomputed by hand from the
infos' ``shield_change``; the worker path is compared with the in-process one.
"""

import json
import math

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")
require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from baselines.safety import SafetyFilter, ShieldSettings  # noqa: E402
from baselines.safety.charge import ChargePolicy  # noqa: E402
from tests.support.hang import run_module  # noqa: E402
from training.core.shield import ShieldTraining  # noqa: E402
from training.sb3.vec_env import BarSwarmVecEnv  # noqa: E402

#: Bars close together (small spawn square), so that ``charge`` makes the filter act in the first steps.
CROWD = {"scenario": "paper_simulation", "n_bars": 4, "max_cycles": 8, "spawn_size": 1.5}
PENALTY = 0.7


def charge_actions(refs, obs, n):
    """Every bar of every copy charges its nearest neighbour (the adversarial policy), from the VecEnv's rows."""
    out = []
    for m, ref in enumerate(refs):
        agents = ref.possible_agents
        act = ChargePolicy(ref)(dict(zip(agents, obs[m * n : (m + 1) * n])))
        out.append(np.stack([act[a] for a in agents]))
    return np.concatenate(out).astype(np.float32)


@pytest.mark.parametrize("n_workers", [0, 1])
def test_the_physics_runs_the_filters_action_and_the_reward_pays_the_penalty(n_workers):
    m_copies, seed, n = 2, 5, CROWD["n_bars"]
    shield = ShieldTraining(PENALTY, ShieldSettings(margin=0.01))
    venv = BarSwarmVecEnv(n_envs=m_copies, seed=seed, n_workers=n_workers, shield=shield, **CROWD)
    refs = [barswarm_v0.parallel_env(**CROWD) for _ in range(m_copies)]
    filters = [SafetyFilter(ref, ShieldSettings(margin=0.01)) for ref in refs]
    try:
        obs = venv.reset()
        last = [ref.reset(seed=seed + m)[0] for m, ref in enumerate(refs)]
        last = [np.stack([o[a] for a in ref.possible_agents]) for o, ref in zip(last, refs)]
        interventions, returns = 0, np.zeros(venv.num_envs)
        for _ in range(CROWD["max_cycles"] - 1):  # within the first episode
            proposed = charge_actions(refs, obs, n)
            obs, rewards, dones, infos = venv.step(proposed)
            assert not dones.any()
            for m, (ref, filt) in enumerate(zip(refs, filters)):
                rows = slice(m * n, (m + 1) * n)
                executed, step = filt(last[m], proposed[rows])
                ref_obs, ref_reward, _, _ = ref.step_array(executed)
                last[m] = ref_obs.copy()
                np.testing.assert_array_equal(obs[rows], ref_obs)  # the physics ran the filter's action
                change = np.array([infos[m * n + k]["shield_change"] for k in range(n)])
                np.testing.assert_array_equal(change, step.change)
                assert [infos[m * n + k]["shield_intervened"] for k in range(n)] == step.intervened.tolist()
                assert [infos[m * n + k]["shield_fallback"] for k in range(n)] == step.fallback.tolist()
                np.testing.assert_allclose(rewards[rows], ref_reward - PENALTY * change, rtol=1e-6, atol=1e-6)
                interventions += int(step.intervened.sum())
                returns[rows] += ref_reward
        assert interventions > 0  # charge makes the filter act: the checks above compared something
        stats = venv.pop_shield_stats()
        agent_steps = venv.num_envs * (CROWD["max_cycles"] - 1)
        assert stats["intervention_rate"] == pytest.approx(interventions / agent_steps)
        assert all(math.isnan(v) for v in venv.pop_shield_stats().values())  # counts restart: no step since
        obs, rewards, dones, infos = venv.step(charge_actions(refs, obs, n))  # the time limit
        assert dones.all()
        for slot, info in enumerate(infos):  # the episode return stays the env's own (as with ActionCost)
            reward = info["episode"]["r"] - returns[slot]
            assert info["TimeLimit.truncated"] is True and abs(reward) < 1.0
            assert rewards[slot] == pytest.approx(reward - PENALTY * info["shield_change"], abs=1e-5)
    finally:
        venv.close()


def test_workers_give_the_in_process_results_with_the_filter():
    shield = ShieldTraining(PENALTY)
    runs = []
    for n_workers in (0, 1):
        venv = BarSwarmVecEnv(n_envs=3, seed=2, n_workers=n_workers, shield=shield, **CROWD)
        refs = [barswarm_v0.parallel_env(**CROWD) for _ in range(3)]
        try:
            obs, steps = venv.reset(), [venv.reset()]
            for _ in range(2 * CROWD["max_cycles"] + 1):  # through two auto-resets
                obs, rewards, dones, infos = venv.step(charge_actions(refs, obs, CROWD["n_bars"]))
                steps.append((obs, rewards, dones, [(i["shield_change"], i["shield_intervened"]) for i in infos]))
            runs.append((steps, venv.pop_shield_stats()))
        finally:
            venv.close()
    (a, stats_a), (b, stats_b) = runs
    np.testing.assert_array_equal(a[0], b[0])
    for (obs_a, rew_a, done_a, info_a), (obs_b, rew_b, done_b, info_b) in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(rew_a, rew_b)
        np.testing.assert_array_equal(done_a, done_b)
        assert info_a == info_b
    assert stats_a == stats_b and stats_a["intervention_rate"] > 0


def test_the_shielded_vec_env_keeps_the_vec_env_contract():
    """Spaces, shapes, dtypes, the shield infos, auto-reset; SB3's VecNormalize and PPO run on it."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = BarSwarmVecEnv(n_envs=2, seed=0, shield=ShieldTraining(), **CROWD)
    env = barswarm_v0.parallel_env(**CROWD)
    assert venv.observation_space == env.observation_space("bar_0")
    assert venv.action_space == env.action_space("bar_0")
    obs = venv.reset()
    assert obs.shape == (8, env.unwrapped.obs_layout.size) and obs.dtype == np.float32
    obs, rewards, dones, infos = venv.step(np.zeros((8, 3), dtype=np.float32))
    assert obs.dtype == np.float32 and rewards.shape == (8,) and rewards.dtype == np.float32
    assert dones.dtype == bool and len(infos) == 8
    assert all({"new_contacts", "shield_intervened", "shield_change", "shield_fallback"} <= set(i) for i in infos)
    assert all(type(i["shield_intervened"]) is bool and type(i["shield_change"]) is float for i in infos)
    model = PPO("MlpPolicy", VecNormalize(venv), n_steps=8, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 8 * CROWD["max_cycles"])  # through an auto-reset
    assert len(model.ep_info_buffer) > 0
    venv.close()


def test_a_bad_shield_is_refused():
    with pytest.raises(TypeError, match="shield="):
        BarSwarmVecEnv(n_envs=1, shield=ShieldSettings(), **CROWD)
    with pytest.raises(ValueError, match=r"ShieldTraining.penalty=-1"):
        ShieldTraining(-1)


# ----------------------------------------------------------- train CLI
SMOKE = [
    *("--n-bars", "4", "--env", "max_cycles=16", "--env", "spawn_size=1.5", "--n-envs", "2"),
    *("--n-steps", "16", "--batch-size", "64", "--n-epochs", "1", "--net-arch", "8", "--seed", "0"),
    *("--checkpoint-freq", "100000", "--eval-freq", "0", "--eval-episodes", "1", "--no-progress-bar"),
]


@pytest.fixture(scope="module")
def shielded_run(tmp_path_factory):
    """A short --shield run whose copies step in the training process and a worker."""
    out = tmp_path_factory.mktemp("shield") / "run"
    args = ("--shield", "--shield-penalty", "0.5", "--shield-setting", "margin=0.01", "--n-workers", "1")
    proc = run_module("training.train", *SMOKE, *args, "--total-timesteps", "256", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_shielded_run_records_the_filter_and_logs_its_interventions(shielded_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = json.loads((shielded_run / "config.json").read_text())
    assert cfg["status"] == "done"
    assert cfg["shield"] == {"penalty": 0.5, "settings": {**vars(ShieldSettings()), "margin": 0.01}}
    assert cfg["args"]["shield"] is True and cfg["args"]["shield_penalty"] == 0.5
    (events,) = (shielded_run / "tb").rglob("events.out.tfevents.*")
    acc = EventAccumulator(str(events.parent))
    acc.Reload()
    for tag in ("shield/intervention_rate", "shield/mean_change"):
        values = [e.value for e in acc.Scalars(tag)]
        assert len(values) == 2 and all(0.0 <= v for v in values), tag  # 256 timesteps: two rollouts of 2 x 4 x 16
    assert all(v <= 1.0 for v in (e.value for e in acc.Scalars("shield/intervention_rate")))


def test_loading_and_compare_know_the_run_was_trained_shielded(shielded_run, tmp_path):
    from training import load_policy

    env = barswarm_v0.parallel_env(n_bars=4, max_cycles=16, spawn_size=1.5)
    assert load_policy(shielded_run, env=env).trained_shield == ShieldTraining(0.5, ShieldSettings(margin=0.01))
    out = tmp_path / "cmp"
    proc = run_module(
        "training.compare", "--models", str(shielded_run), "--names", "safe", "--baselines", "idle",
        "--episodes", "1", "--out", str(out), "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "trained with the safety filter in the loop; evaluated without it: safe" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trained_with_shield"] == {"safe": json.loads((shielded_run / "config.json").read_text())["shield"]}
    assert "intervention_rate" not in (out / "summary.md").read_text()  # evaluated without the filter


def test_an_unshielded_run_records_no_filter(tmp_path):
    from training.sb3.train import TrainArgs, new_run_record, validate

    args = TrainArgs(n_bars=4, env=["max_cycles=16"], n_envs=1, out=str(tmp_path / "run"))
    config = validate(args)
    record = new_run_record(args, config, barswarm_v0.parallel_env(config=config).observation_space("bar_0"))
    assert record["shield"] is None
    assert load_the_shipped_mlp().trained_shield is None


def load_the_shipped_mlp():
    from training import PRETRAINED_MLP_DIR, load_policy

    return load_policy(PRETRAINED_MLP_DIR)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--shield-penalty", "0.5"], "--shield-penalty=0.5 needs --shield"),
        (["--shield", "--shield-penalty", "-0.1"], "--shield-penalty=-0.1 is invalid: must be >= 0"),
        (["--shield-setting", "margin=0.01"], "--shield-setting margin=0.01 needs --shield"),
        (["--shield", "--shield-setting", "gap=1"], "--shield-setting 'gap=1' is invalid: give KEY=VALUE"),
        (["--shield", "--shield-setting", "rate=2"], "ShieldSettings.rate=2.0 is invalid"),
        (["--shield", "--vec-env", "supersuit"], "--shield needs --vec-env native"),
    ],
)
def test_shield_misuse_is_one_line(args, message, tmp_path, capsys):
    from training.sb3.train import main

    out = tmp_path / "empty"
    assert main([*args, "--out", str(out), "--no-progress-bar"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()  # validated before anything was written


# ----------------------------------------------------------- --init-from (RL on top of an earlier run)
def test_init_from_starts_from_the_runs_weights(shielded_run, tmp_path):
    import torch

    from training import load_policy
    from training.sb3.train import parse_args, prepare, start_fresh

    argv = [*SMOKE, "--init-from", str(shielded_run), "--log-std-init", "-2.5", "--out", str(tmp_path / "run")]
    seg = start_fresh(prepare(*parse_args(argv)), tmp_path / "run")
    source = load_policy(shielded_run).model.policy.state_dict()
    started = seg.model.policy.state_dict()
    assert set(source) == set(started) and "log_std" in source
    assert all(torch.equal(source[k], started[k]) for k in source if k != "log_std")
    assert torch.equal(started["log_std"], torch.full((3,), -2.5))  # the exploration starts at --log-std-init
    seg.venv.close()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--net-arch", "16"], "its --net-arch is [8], this run's [16]"),
        (["--n-bars", "5"], "its MLP reads observations of size 25, this env gives 32"),
        (["--policy", "set"], "is not the one of this run"),
    ],
)
def test_init_from_a_run_of_another_architecture_is_refused(shielded_run, tmp_path, capsys, args, message):
    from training.sb3.train import main

    out = tmp_path / "empty"
    assert main([*SMOKE, *args, "--init-from", str(shielded_run), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and not out.exists()


# ----------------------------------------------------------- --shield-penalty-kind count
def test_the_count_penalty_pays_w_per_intervention():
    """Oracle: the same copies with no penalty give the env's rewards; the count kind subtracts W per changed step."""
    counted = ShieldTraining(PENALTY, ShieldSettings(margin=0.01), penalty_kind="count")
    free = ShieldTraining(0.0, ShieldSettings(margin=0.01))
    venvs = [BarSwarmVecEnv(n_envs=2, seed=5, shield=s, **CROWD) for s in (counted, free)]
    refs = [barswarm_v0.parallel_env(**CROWD) for _ in range(2)]
    try:
        obs = [v.reset() for v in venvs]
        np.testing.assert_array_equal(obs[0], obs[1])
        interventions = 0
        for _ in range(CROWD["max_cycles"] - 1):
            proposed = charge_actions(refs, obs[0], CROWD["n_bars"])
            (obs_c, rew_c, _, info_c), (obs_f, rew_f, _, info_f) = (v.step(proposed) for v in venvs)
            np.testing.assert_array_equal(obs_c, obs_f)  # the penalty does not touch the physics
            hit = np.array([i["shield_intervened"] for i in info_c], dtype=float)
            assert hit.tolist() == [float(i["shield_intervened"]) for i in info_f]
            np.testing.assert_allclose(rew_c, rew_f - PENALTY * hit, rtol=1e-6, atol=1e-6)
            interventions += int(hit.sum())
            obs = [obs_c, obs_f]
        assert interventions > 0  # charge makes the filter act: the rewards above differed somewhere
    finally:
        for v in venvs:
            v.close()


def test_the_penalty_kind_is_recorded_and_read_back():
    from training.core.shield import from_record, shield_training

    counted = shield_training(True, 2.0, ["margin=0.01"], "count")
    assert counted == ShieldTraining(2.0, ShieldSettings(margin=0.01), "count")
    assert counted.record()["penalty_kind"] == "count"
    assert from_record({"shield": counted.record()}) == counted
    assert "penalty_kind" not in ShieldTraining().record()  # size-penalty records keep their format
    assert from_record({"shield": ShieldTraining(0.5).record()}).penalty_kind == "size"
    assert shield_training(True, None, [], None) == ShieldTraining()
    with pytest.raises(ValueError, match=r"ShieldTraining.penalty_kind='often' is invalid: choose from size, count"):
        ShieldTraining(penalty_kind="often")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--shield-penalty-kind", "count"], "--shield-penalty-kind=count needs --shield"),
        (["--shield", "--shield-penalty-kind", "often"], "--shield-penalty-kind='often' is invalid: choose from"),
    ],
)
def test_penalty_kind_misuse_is_one_line(args, message, tmp_path, capsys):
    from training.sb3.train import main

    out = tmp_path / "empty"
    assert main([*args, "--out", str(out), "--no-progress-bar"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()
