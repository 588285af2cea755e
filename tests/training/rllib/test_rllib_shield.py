"""RLlib with the safety filter in the loop (``--shield``): the env runners' env, the run record and the metrics.

Oracles: ``SafetyFilter`` called directly on the observations the env last returned and a plain env
stepped with its output; the penalty recomputed by hand from the infos.
"""

import csv
import json
import math

import numpy as np
import pytest

from tests.support.optional import require

ray = require("ray")

from barswarm_env import barswarm_v0  # noqa: E402
from baselines.policies import make_policy  # noqa: E402
from baselines.safety import SafetyFilter, ShieldedEnv, ShieldSettings  # noqa: E402
from training.core.shield import ShieldTraining  # noqa: E402
from training.rllib import train as rllib_train  # noqa: E402
from training.rllib.algorithm import env_config  # noqa: E402
from training.rllib.env import make_env  # noqa: E402

KW = {"scenario": "paper_simulation", "n_bars": 4, "max_cycles": 10, "spawn_size": 1.5}


def test_the_env_runners_env_runs_the_filters_action_and_pays_the_penalty():
    args = rllib_train.parse_args(["--n-bars", "4", "--env", "max_cycles=10", "--env", "spawn_size=1.5", "--shield",
                                   "--shield-penalty", "0.6", "--shield-setting", "margin=0.01"])  # fmt: skip
    config = rllib_train.validate(args)
    env = make_env(env_config(args, config))
    assert isinstance(env.par_env, ShieldedEnv) and env.par_env.penalty == 0.6
    assert env.par_env.safety_filter.settings == ShieldSettings(margin=0.01)
    plain = barswarm_v0.parallel_env(config=config)
    filt = SafetyFilter(plain, ShieldSettings(margin=0.01))
    obs, _ = env.reset(seed=7)
    ref_obs, _ = plain.reset(seed=7)
    policy, interventions = make_policy("charge", plain, 0), 0
    for _ in range(KW["max_cycles"] - 1):
        proposed = policy(obs)
        obs, rewards, _, _, infos = env.step(proposed)
        executed, step = filt.filter_agents(ref_obs, proposed)
        ref_obs, ref_rewards, _, _, _ = plain.step(executed)
        for a in plain.possible_agents:
            np.testing.assert_array_equal(obs[a], ref_obs[a])
            assert rewards[a] == pytest.approx(ref_rewards[a] - 0.6 * infos[a]["shield_change"], abs=1e-12)
        interventions += int(step.intervened.sum())
    assert interventions > 0


def test_without_shield_the_env_is_the_plain_one():
    args = rllib_train.parse_args(["--n-bars", "4"])
    config = rllib_train.validate(args)
    assert env_config(args, config) == config.to_dict()
    assert not isinstance(make_env(env_config(args, config)).par_env, ShieldedEnv)


def test_a_shielded_iteration_writes_the_record_and_the_interventions(tmp_path):
    out = tmp_path / "run"
    argv = [
        *("--n-bars", "3", "--env", "max_cycles=20", "--env", "spawn_size=1.5", "--train-batch-size", "40"),
        *("--minibatch-size", "40", "--num-epochs", "1", "--num-env-runners", "1", "--hiddens", "8"),
        *("--iterations", "1", "--shield", "--shield-penalty", "0.25", "--out", str(out)),
    ]
    args = rllib_train.parse_args(argv)
    config = rllib_train.validate(args)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        algo = rllib_train.build_algorithm(args, config)
        try:
            rllib_train.train(args, config, algo)
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["shield"] == ShieldTraining(0.25).record()
    assert cfg["args"]["shield"] is True
    with (out / "metrics.csv").open() as fh:
        (row,) = list(csv.DictReader(fh))
    rate, change = float(row["shield_intervention_rate"]), float(row["shield_mean_change"])
    assert 0.0 <= rate <= 1.0 and change >= 0.0 and math.isfinite(rate) and math.isfinite(change)
