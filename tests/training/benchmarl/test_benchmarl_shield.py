"""BenchMARL / TorchRL with the safety filter in the loop (``--shield``): the env, the logged keys, the CLI.

Oracles: ``SafetyFilter`` called directly on the observation the TorchRL env returned, and a copy
of the barswarm env (a pickle replays its episode) stepped with the filter's output; the penalty
recomputed by hand from the infos; TorchRL's ``check_env_specs``; a hand-built batch for the logs.
"""

import copy
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support.optional import require

benchmarl = require("benchmarl")

import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from baselines.policies import make_policy  # noqa: E402
from baselines.safety import SafetyFilter, ShieldSettings  # noqa: E402
from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from training.benchmarl.policy import read_run_config  # noqa: E402
from training.benchmarl.run import shield_argv  # noqa: E402
from training.benchmarl.task import BarSwarmClass, BarSwarmTask  # noqa: E402
from training.benchmarl.torchrl_env import GROUP, make_torchrl_env  # noqa: E402
from training.core.shield import ShieldTraining  # noqa: E402

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[3]
KW = {"scenario": "paper_simulation", "n_bars": 4, "max_cycles": 10, "spawn_size": 1.5}
SHIELD_KEYS = ("shield_intervened", "shield_change", "shield_fallback")


def test_the_torchrl_env_runs_the_filters_action_and_pays_the_penalty():
    w = 0.4
    env = make_torchrl_env(seed=3, shield=ShieldTraining(w, ShieldSettings(margin=0.01)), **KW)
    check_env_specs(env, seed=None)
    base = env.base_env._env.unwrapped  # the barswarm env under the ShieldedEnv
    filt = SafetyFilter(base, ShieldSettings(margin=0.01))
    td = env.reset()
    interventions = 0
    for _ in range(KW["max_cycles"] - 1):
        obs = td[GROUP, "observation"].numpy()
        actions = make_policy("charge", base, 0)({f"bar_{k}": obs[k] for k in range(KW["n_bars"])})
        proposed = np.stack([actions[f"bar_{k}"] for k in range(KW["n_bars"])])
        executed, step = filt(obs, proposed)
        replica = copy.deepcopy(base)
        ref_obs, ref_reward, _, _ = replica.step_array(executed)
        td[GROUP, "action"] = torch.as_tensor(proposed)
        td = env.step(td)
        nxt = td["next"]
        np.testing.assert_array_equal(nxt[GROUP, "observation"].numpy(), ref_obs)  # the physics ran the filter's
        np.testing.assert_array_equal(td[GROUP, "action"].numpy(), proposed.astype(np.float32))  # the policy's own
        change = nxt[GROUP, "info", "shield_change"].numpy()
        np.testing.assert_allclose(change, step.change, rtol=1e-6)
        np.testing.assert_allclose(nxt[GROUP, "reward"].numpy()[:, 0], ref_reward - w * step.change, atol=1e-5)
        interventions += int(step.intervened.sum())
        td = td["next"].exclude("reward", "done", "terminated", "truncated")  # TorchRL's step_mdp, by hand
    assert interventions > 0


def test_log_info_reports_the_filters_interventions_over_the_batch():
    info = {
        "shield_intervened": torch.tensor([[[1.0], [0.0]], [[0.0], [0.0]]]),
        "shield_change": torch.tensor([[[0.5], [0.0]], [[0.0], [0.1]]]),
    }
    batch = TensorDict({"next": {GROUP: {"info": info}}}, batch_size=[2])
    logged = BarSwarmClass.log_info(batch)
    assert logged == {
        "collection/barswarm/shield_intervention_rate": pytest.approx(1 / 4),
        "collection/barswarm/shield_mean_change": pytest.approx(0.6 / 4),
    }
    assert BarSwarmClass.log_info(TensorDict({"next": {GROUP: {}}}, batch_size=[2])) == {}


def test_the_task_options_are_checked():
    options = {"shield": True, "shield_penalty": 0.2, "shield_settings": {"rate": 0.4}}
    task = BarSwarmTask.PAPER_EXPERIMENT.get_task(options)
    assert task.shield() == ShieldTraining(0.2, ShieldSettings(rate=0.4))
    assert BarSwarmTask.PAPER_EXPERIMENT.get_task({}).shield() is None
    assert BarSwarmTask.PAPER_EXPERIMENT.get_task({"shield": True}).shield() == ShieldTraining()
    for config, error, message in [
        ({"shield_penalty": 0.2}, ValueError, "--shield-penalty=0.2 needs --shield"),
        ({"shield": True, "shield_penalty": -1}, ValueError, "--shield-penalty=-1 is invalid"),
        ({"shield": "yes"}, TypeError, "shield must be true or false"),
        ({"shield": True, "shield_settings": {"margin": -1}}, ValueError, "ShieldSettings.margin=-1.0 is invalid"),
    ]:
        with pytest.raises(error, match=message):
            BarSwarmTask.PAPER_EXPERIMENT.get_task(config).env_config()
    with pytest.raises(ValueError, match="aec=True"):
        make_torchrl_env(aec=True, shield=ShieldTraining(), **KW)


def test_shield_flags_become_task_options():
    argv = ["algorithm=ippo", "--shield", "--shield-penalty", "0.3", "--shield-setting=margin=0.01"]
    assert shield_argv(argv) == [
        "algorithm=ippo", "++task.shield=true", "++task.shield_penalty=0.3", "++task.shield_settings.margin=0.01"
    ]  # fmt: skip
    with pytest.raises(ValueError, match="--shield-penalty needs a value"):
        shield_argv(["--shield", "--shield-penalty"])


def _cli(*args, cwd):
    cmd = [sys.executable, "-m", "training.benchmarl_run", *args]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=HANG_TIMEOUT)


def test_a_shielded_cli_run_exports_the_record_and_logs_the_interventions(tmp_path):
    experiment = {
        "max_n_frames": 40, "on_policy_collected_frames_per_batch": 40, "on_policy_n_envs_per_worker": 2,
        "on_policy_n_minibatch_iters": 1, "on_policy_minibatch_size": 20, "evaluation_interval": 40,
        "evaluation_episodes": 1,
    }  # fmt: skip
    proc = _cli(
        "algorithm=ippo", "task=barswarm/paper_experiment", "task.max_cycles=20", "++task.spawn_size=1.0",
        *(f"experiment.{k}={v}" for k, v in experiment.items()), "--shield", "--shield-penalty", "0.3",
        f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    export = next((tmp_path / "run").glob("ippo_paper_experiment_mlp_*/barswarm_policy"))
    assert read_run_config(export)["shield"] == ShieldTraining(0.3).record()
    for name in ("shield_intervention_rate", "shield_mean_change"):
        with next((tmp_path / "run").rglob(f"collection_barswarm_{name}.csv")).open() as fh:
            values = [float(r[1]) for r in csv.reader(fh)]
        assert values and all(0.0 <= v for v in values), name


def test_shield_misuse_is_one_line(tmp_path):
    proc = _cli("algorithm=ippo", "task=barswarm/paper_experiment", "--shield-penalty", "0.3", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--shield-penalty=0.3 needs --shield" in proc.stderr, proc.stderr
