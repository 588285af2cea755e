"""The teacher of the imitation phase (training.sb3.teacher): ``--teacher NAME`` and ``--teacher-env KEY=VALUE``.

Oracles: the teacher built by hand (``make_policy`` on an env of the overridden config, ``shielded`` for
``+shield``) applied to the stored observations of each step, and today's labelling (the expert built on
the rollout env itself) replayed step by step from the same seed.
"""

import json

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0, make_config  # noqa: E402
from baselines.policies import POLICIES, make_policy  # noqa: E402
from baselines.safety import shielded  # noqa: E402
from baselines.swarm_law import SwarmLawPolicy  # noqa: E402
from tests.support.hang import run_module  # noqa: E402
from training.sb3.dagger import DaggerOptions, collect_round, dagger_seed_base, rollout_configs  # noqa: E402
from training.sb3.imitation import collect_demonstrations, dart_behaviour  # noqa: E402
from training.sb3.teacher import Teacher, check_observation_only  # noqa: E402

#: A small crowded swarm: the bars meet within a few steps, so the filter intervenes and the barrier term matters.
CROWDED = {"n_bars": 8, "max_cycles": 40, "spawn_size": 1.8, "barrier": "clearance"}
SEED = 5000


def crowded_config(**extra):
    return make_config(**{**CROWDED, **extra})


def by_step(demos, n_bars: int):
    """(steps, n_bars, width) views of the stored observations and labels (rows are (episode, step, agent))."""
    return demos.obs.reshape(-1, n_bars, demos.obs.shape[1]), demos.actions.reshape(-1, n_bars, demos.actions.shape[1])


def hand_labels(policy, demos, n_bars: int) -> np.ndarray:
    """``policy`` on every stored step's observations (all agents of the step at once), stacked like the labels."""
    agents = [f"bar_{k}" for k in range(n_bars)]
    obs, _ = by_step(demos, n_bars)
    out = []
    for step in obs:
        actions = policy(dict(zip(agents, step)))
        out.append(np.stack([actions[a] for a in agents]))
    return np.concatenate(out)


def todays_demonstrations(config, episodes: int, seed: int, noise: float):
    """The labelling before the teacher existed: the expert built on the rollout env itself (the oracle of the
    default's bit-for-bit equality)."""
    env = barswarm_v0.parallel_env(config=config)
    expert = make_policy("expert", env)
    agents = list(env.possible_agents)
    rng = np.random.default_rng(seed)
    behaviour = dart_behaviour(noise)
    obs_rows, act_rows = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        while env.agents:
            stacked = np.stack([obs[a] for a in agents])
            labels = expert(obs)
            label = np.stack([labels[a] for a in agents])
            executed = np.asarray(behaviour(stacked, label, rng), dtype=np.float32)
            obs, *_ = env.step(dict(zip(agents, executed.astype(np.float32))))
            obs_rows.append(stacked)
            act_rows.append(label)
    return np.concatenate(obs_rows).astype(np.float32), np.concatenate(act_rows).astype(np.float32)


def test_the_default_teacher_gives_todays_expert_demonstrations_bit_for_bit():
    config = crowded_config()
    obs, actions = todays_demonstrations(config, 2, SEED, 0.2)
    demos = collect_demonstrations(config, 2, SEED, 0.2)
    assert np.array_equal(demos.obs, obs) and np.array_equal(demos.actions, actions)
    same = collect_demonstrations(config, 2, SEED, 0.2, teacher=Teacher())
    assert np.array_equal(same.obs, obs) and np.array_equal(same.actions, actions)


def test_shield_teacher_labels_are_the_shielded_experts_actions_on_the_rollouts_observations():
    config = crowded_config()
    demos = collect_demonstrations(config, 1, SEED, 0.5, teacher=Teacher("expert+shield"))
    own_env = barswarm_v0.parallel_env(config=config)
    oracle = shielded(SwarmLawPolicy(own_env), own_env)
    np.testing.assert_array_equal(demos.actions, hand_labels(oracle, demos, config.n_bars))
    plain = hand_labels(SwarmLawPolicy(own_env), demos, config.n_bars)
    changed = np.any(plain != demos.actions, axis=1)
    assert changed.any(), "the filter never changed the expert's label: the crowded swarm must make it intervene"
    assert oracle.interventions >= int(changed.sum())


def test_a_teacher_env_override_changes_the_labels_as_the_hand_built_teacher_does():
    config = crowded_config()
    teacher = Teacher("expert", (("repulsion", 3 * config.repulsion),))
    demos = collect_demonstrations(config, 1, SEED, 0.2, teacher=teacher)
    stronger = barswarm_v0.parallel_env(config=crowded_config(repulsion=3 * config.repulsion))
    np.testing.assert_array_equal(demos.actions, hand_labels(SwarmLawPolicy(stronger), demos, config.n_bars))
    own = hand_labels(SwarmLawPolicy(barswarm_v0.parallel_env(config=config)), demos, config.n_bars)
    assert np.any(own != demos.actions), "a threefold repulsion left every label unchanged"
    # the learner's env keeps its own config: the observations are today's rollout of these labels' executed actions
    assert demos.obs.shape[1] == barswarm_v0.parallel_env(config=config).unwrapped.obs_layout.size


def test_dagger_labels_the_learners_states_with_the_teacher(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    from training.core.seeds import train_seed_base
    from training.sb3.setup import algo_kwargs, make_vec_env
    from training.sb3.train import demonstration_configs
    from training.sb3.train_args import TrainArgs, validate

    torch.set_num_threads(1)
    args = TrainArgs(
        policy="set", sizes=[3, 4], n_bars=4, env=["max_cycles=20"], n_envs=1, n_steps=16,
        batch_size=64, set_embed=[8], net_arch=[8], progress_bar=False,
    )  # fmt: skip
    config = validate(args)
    set_random_seed(0)
    model = PPO("MlpPolicy", make_vec_env(args, config, train_seed_base(0)), device="cpu", **algo_kwargs(args))
    configs = demonstration_configs(args, config)
    options = DaggerOptions(rounds=1, episodes=2, beta=0.5, crowd=0.5)
    teacher = Teacher("expert+shield", (("repulsion", 0.06),))
    visits = collect_round(model, configs, options, 1, dagger_seed_base(0), teacher=teacher)
    for c, v in zip(rollout_configs(configs, options), visits):
        env = barswarm_v0.parallel_env(config=make_config(**{**c.to_dict(), "repulsion": 0.06}))
        oracle = shielded(SwarmLawPolicy(env), env)
        labels = hand_labels(oracle, v.group.demos, c.n_bars)
        np.testing.assert_array_equal(v.group.demos.actions, labels)
        plain = barswarm_v0.parallel_env(config=c)
        assert np.any(hand_labels(make_policy("expert", plain), v.group.demos, c.n_bars) != labels)
        # the mixture's expert actions are the teacher's labels
        np.testing.assert_array_equal(v.executed[v.by_expert], labels[v.by_expert])


@pytest.mark.parametrize(
    "teacher, message",
    [
        (Teacher("no_such_policy"), "teacher='no_such_policy' is invalid: must be a registered policy name"),
        (Teacher("expert", (("observed_neighbors", 1),)), "teacher env field 'observed_neighbors' is invalid"),
        (Teacher("expert", (("n_bars", 5),)), "teacher env field 'n_bars' is invalid"),
        (Teacher("expert", (("embodiment", "unicycle"),)), "teacher env field 'embodiment' is invalid"),
        (Teacher("expert", (("no_such_field", 1),)), "teacher env field 'no_such_field' is invalid: not an env"),
        (Teacher("expert", (("repulsion", -1.0),)), "teacher env repulsion=-1.0 is invalid"),
        (Teacher("expert", (("topology", "no_such_graph"),)), "teacher env topology='no_such_graph' is invalid"),
    ],
)
def test_bad_teachers_are_refused_naming_the_field(teacher, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        teacher.check(crowded_config())


def test_a_teacher_that_reads_env_state_is_refused(monkeypatch):
    class Peeker:
        """Acts on the poses of the env it was built on, not on the observations."""

        def __init__(self, env):
            self.env = env.unwrapped

        def __call__(self, observations):
            poses = np.asarray(self.env.poses)  # (n_bars, 3): x, y, theta of the env's own bars
            return {a: np.clip(poses[k], -1, 1).astype(np.float32) for k, a in enumerate(observations)}

    monkeypatch.setitem(POLICIES._descriptions, "peeker", "reads env state")
    monkeypatch.setitem(POLICIES._factories, "peeker", lambda env, seed: Peeker(env))
    with pytest.raises(ValueError, match="teacher='peeker' is invalid: its actions depend on the env"):
        check_observation_only(Teacher("peeker"), crowded_config())
    for name in ("expert", "expert+shield", "expert_robust", "expert_bare"):
        check_observation_only(Teacher(name), crowded_config())  # the experts read the observation only


TINY_CLI = [
    *("--policy", "set", "--sizes", "3", "4", "--n-bars", "4", "--env", "max_cycles=20"),
    *("--n-envs", "1", "--set-embed", "8", "--net-arch", "8", "--bc-value-epochs", "0"),
    *("--bc-warmstart", "2", "--bc-epochs", "1", "--total-timesteps", "0", "--no-progress-bar"),
]


def test_the_teacher_is_recorded_in_config_json_and_bc_json(tmp_path):
    out = tmp_path / "run"
    teacher = ("--teacher", "expert+shield", "--teacher-env", "repulsion=0.06", "--dagger-rounds", "1")
    proc = run_module("training.train", *TINY_CLI, *teacher, "--dagger-episodes", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "config.json").read_text())
    bc = json.loads((out / "bc.json").read_text())
    assert record["args"]["teacher"] == "expert+shield" and record["args"]["teacher_env"] == ["repulsion=0.06"]
    assert bc["teacher"] == record["bc"]["teacher"] == {"name": "expert+shield", "env": {"repulsion": 0.06}}
    assert record["env"]["repulsion"] == make_config().repulsion  # the learner's env keeps its own config


@pytest.mark.parametrize(
    "args, message",
    [
        (["--teacher", "no_such_policy"], "--teacher='no_such_policy' is invalid"),
        (["--teacher-env", "observed_neighbors=2"], "--teacher-env field 'observed_neighbors' is invalid"),
        (["--teacher-env", "repulsion=-1"], "--teacher-env repulsion=-1 is invalid"),
        (["--teacher-env", "repulsion"], "--teacher-env 'repulsion' is invalid: expected KEY=VALUE"),
    ],
)
def test_bad_teacher_options_are_one_line_errors_before_anything_is_written(args, message, tmp_path, capsys):
    proc = run_train(*TINY_CLI, *args, "--out", str(tmp_path / "run"), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_the_teacher_needs_the_imitation_phase(tmp_path):
    proc = run_module("training.train", "--teacher", "expert+shield", "--out", str(tmp_path / "run"))
    assert proc.returncode == 2 and "--teacher needs --bc-warmstart" in proc.stderr
    assert not (tmp_path / "run").exists()
