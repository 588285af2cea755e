"""BenchMARL on barswarm: the task family, a tiny MAPPO run, its exported policy in training.compare, the CLI.

Skipped only when BenchMARL (the ``benchmarl`` extra) is not installed. One module
fixture trains MAPPO with MLPs for 200 frames (2 iterations of 100, 3 bars, 25-step
episodes, an evaluation after each) through BenchMARL's Python API and exports the
policy; the tests read what it wrote. Oracles: BenchMARL's own policy module (the
exported policy must act like it), the barswarm env (seeds, configs), and
``training.compare``'s table.
"""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support.optional import require

benchmarl = require("benchmarl")

import torch  # noqa: E402
from benchmarl.algorithms import IppoConfig, MappoConfig  # noqa: E402
from benchmarl.environments import task_config_registry  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models import DeepsetsConfig, GnnConfig, MlpConfig  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402

import training  # noqa: E402
from barswarm_env import barswarm_v0, make_config  # noqa: E402
from barswarm_env.construction import SCENARIO_PRESETS  # noqa: E402
from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from training import compare  # noqa: E402
from training.benchmarl.policy import (  # noqa: E402
    BenchMARLPolicy,
    export_policy,
    is_benchmarl_run,
    load_benchmarl_policy,
    read_run_config,
)
from training.benchmarl.task import (  # noqa: E402
    TASK_CONF_DIR,
    BarSwarmClass,
    BarSwarmTask,
    SwarmMetricsCallback,
    training_seeds,
)
from training.benchmarl.torchrl_env import GROUP, METRICS_KEY, SWARM_KEYS  # noqa: E402
from training.core.layout import LayoutMismatchError  # noqa: E402

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[3]
MAX_CYCLES = 25
#: A run of 2 iterations of 100 frames (2 envs x 50 steps), one minibatch pass each, evaluated after each.
TINY = {
    "max_n_frames": 200,
    "on_policy_collected_frames_per_batch": 100,
    "on_policy_n_envs_per_worker": 2,
    "on_policy_n_minibatch_iters": 1,
    "on_policy_minibatch_size": 50,
    "evaluation_interval": 100,
    "evaluation_episodes": 2,
    "loggers": ["csv"],
    "render": False,
}


def tiny_config(save_folder, **overrides) -> ExperimentConfig:
    cfg = ExperimentConfig.get_from_yaml()
    for key, value in {**TINY, **overrides, "save_folder": str(save_folder)}.items():
        setattr(cfg, key, value)
    return cfg


def tiny_task():
    task = BarSwarmTask.PAPER_EXPERIMENT.get_from_yaml()
    task.config["max_cycles"] = MAX_CYCLES
    return task


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("benchmarl")
    callback = SwarmMetricsCallback()
    experiment = Experiment(
        task=tiny_task(),
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=tiny_config(root),
        callbacks=[callback],
    )
    experiment.run()
    export = export_policy(experiment, root / "export")
    return experiment, callback, export


# ------------------------------------------------------------------ the task family
def test_one_task_per_scenario_each_with_its_yaml():
    assert [t.name.lower() for t in BarSwarmTask] == list(SCENARIO_PRESETS)
    for task in BarSwarmTask:
        assert (TASK_CONF_DIR / f"{task.name.lower()}.yaml").is_file()
        assert task_config_registry[f"barswarm/{task.name.lower()}"] is task
        assert task.get_from_yaml().env_config() == make_config(scenario=task.name.lower())
    assert BarSwarmTask.PAPER_SIMULATION.get_from_yaml().env_config().n_bars == 10
    assert BarSwarmTask.PAPER_EXPERIMENT.get_from_yaml().env_config().n_bars == 3


def test_task_config_overrides_and_bad_fields():
    task = BarSwarmTask.PAPER_SIMULATION.get_task({"embodiment": "unicycle", "topology": "proximity", "n_bars": 5})
    cfg = task.env_config()
    assert (cfg.scenario, cfg.embodiment, cfg.topology, cfg.n_bars) == ("paper_simulation", "unicycle", "proximity", 5)
    with pytest.raises(TypeError, match="n_barz"):
        BarSwarmTask.PAPER_SIMULATION.get_task({"n_barz": 5}).env_config()
    with pytest.raises(ValueError, match="max_cycles"):
        BarSwarmTask.PAPER_SIMULATION.get_task({"max_cycles": 0}).env_config()
    with pytest.raises(ValueError, match="continuous"):
        BarSwarmTask.PAPER_SIMULATION.get_from_yaml().get_env_fun(2, False, 0, "cpu")


def test_sub_envs_are_seeded_seed_plus_k():
    """Sub-env k starts its stream with reset(seed=seed + k) (BenchMARL's PettingZoo tasks give all the same seed)."""
    task = tiny_task()
    env = task.get_env_fun(num_envs=3, continuous_actions=True, seed=5, device="cpu")()
    assert env.batch_size == (3,)
    state = env.reset()["state"].numpy()
    for k in range(3):
        ref = barswarm_v0.parallel_env(config=task.env_config())
        ref.reset(seed=5 + k)
        ref.reset()  # the wrapper's first episode is the second reset of its stream
        np.testing.assert_allclose(state[k], ref.state(), rtol=1e-6)
    assert training_seeds(5, 3) == [5, 7]
    env.close()


def test_specs_are_what_benchmarl_expects():
    task = tiny_task()
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
    env.reset()
    assert task.group_map(env) == {GROUP: ["bar_0", "bar_1", "bar_2"]}
    assert list(task.observation_spec(env).keys(True, True)) == [(GROUP, "observation")]
    assert task.observation_spec(env)[GROUP].shape == (3,)
    assert list(task.state_spec(env).keys()) == ["state"]
    assert task.action_spec(env)[GROUP, "action"].shape == (3, 3)
    assert task.max_steps(env) == MAX_CYCLES
    env.close()
    sets = BarSwarmTask.PAPER_EXPERIMENT.get_task({"neighbor_sets": True})
    env = sets.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
    td = env.reset()
    spec = sets.observation_spec(env)
    assert list(spec.keys(True, True)) == [(GROUP, "own"), (GROUP, "neighbors")]
    assert spec[GROUP, "own"].shape == (3, 4) and spec[GROUP, "neighbors"].shape == (3, 2, 7)
    flat = td[GROUP, "observation"]  # the split is the flat observation, by its named slices
    assert torch.equal(torch.cat([td[GROUP, "own"], td[GROUP, "neighbors"].flatten(-2)], -1), flat)
    env.close()
    with pytest.raises(TypeError, match="neighbor_sets"):
        BarSwarmTask.PAPER_EXPERIMENT.get_task({"neighbor_sets": "yes"}).env_config()


def test_log_info_averages_the_metrics_of_finished_episodes():
    done = torch.zeros(2, 4, 1, dtype=torch.bool)
    done[0, 1] = done[1, 3] = True
    values = torch.arange(8, dtype=torch.float32).reshape(2, 4, 1)
    swarm = {k: values + i for i, k in enumerate(SWARM_KEYS)}
    batch = TensorDict({"next": {"done": done, METRICS_KEY: swarm}}, batch_size=[2, 4])
    logged = BarSwarmClass.log_info(batch)
    for i, k in enumerate(SWARM_KEYS):
        assert logged[f"collection/barswarm/{k}"] == pytest.approx((1 + 7) / 2 + i)
    assert BarSwarmClass.log_info(batch.exclude(("next", "done"))) == {}
    assert BarSwarmClass.log_info(TensorDict({"next": {"done": torch.zeros(2, 4, 1, dtype=torch.bool)}}, [2, 4])) == {}


# ----------------------------------------------------------------- the tiny run
def test_tiny_mappo_run_logs_swarm_metrics_next_to_the_return(trained):
    experiment, callback, _ = trained
    assert experiment.total_frames == TINY["max_n_frames"]
    assert [h["frames"] for h in callback.history] == [100, 200]
    for h in callback.history:
        assert set(h) == {"frames", *SWARM_KEYS}
        assert all(np.isfinite(v) for v in h.values())
    scalars = next(experiment.folder_name.rglob("scalars"))
    names = {p.stem for p in scalars.glob("*.csv")}
    assert "eval_reward_episode_reward_mean" in names
    for k in SWARM_KEYS:
        assert f"eval_barswarm_{k}" in names and f"collection_barswarm_{k}" in names
    with (scalars / "eval_barswarm_j_reduction.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert [float(r[1]) for r in rows] == pytest.approx([h["j_reduction"] for h in callback.history], rel=1e-6)


def test_a_tiny_mappo_run_goes_on_through_a_failed_bar(tmp_path):
    """A bar fails at step 10 of every episode: the run collects and evaluates all its frames (issue 27's route)."""
    task = tiny_task()
    task.config.update(failure_step=10, failure_count=1)
    callback = SwarmMetricsCallback()
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=tiny_config(tmp_path),
        callbacks=[callback],
    )
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    rollout = env.rollout(MAX_CYCLES, break_when_any_done=False)
    mask = rollout["next", "bar", "mask"].reshape(MAX_CYCLES, -1)  # (step, bar)
    assert mask[:9].all()  # every bar live through step 9
    assert (~mask[9:-1]).sum(-1).eq(1).all()  # from step 10 on one slot is masked, until the time limit
    experiment.run()
    assert experiment.total_frames == TINY["max_n_frames"]
    assert [h["frames"] for h in callback.history] == [100, 200]


def test_exported_policy_acts_like_benchmarl_s_policy(trained):
    experiment, _, export = trained
    assert is_benchmarl_run(export) and not is_benchmarl_run(export.parent)
    cfg = read_run_config(export)
    assert (cfg["library"], cfg["algo"], cfg["model"], cfg["frames"]) == ("benchmarl", "mappo", "mlp", 200)
    assert cfg["training_seeds"]["rollouts"] == [[0, 1]]
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    policy = training.load_policy(export, env=env)
    assert isinstance(policy, BenchMARLPolicy)
    obs, _ = env.reset(seed=1000)
    for _ in range(3):
        actions = policy(obs)
        stacked = torch.as_tensor(np.stack([obs[a] for a in env.agents]))
        td = TensorDict({GROUP: TensorDict({"observation": stacked}, batch_size=[3])}, batch_size=[])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            expected = experiment.policy(td)[GROUP, "action"].numpy()
        np.testing.assert_allclose(np.stack([actions[a] for a in env.agents]), expected, rtol=1e-6)
        assert all(np.all(np.abs(a) <= 1) for a in actions.values())
        obs, *_ = env.step(actions)


def test_exported_policy_refuses_an_env_it_does_not_fit(trained):
    _, _, export = trained
    with pytest.raises(LayoutMismatchError, match="size"):
        load_benchmarl_policy(export, env=barswarm_v0.parallel_env(n_bars=5))
    with pytest.raises(LayoutMismatchError, match="n_bars=4"):  # same observation layout, one bar more
        load_benchmarl_policy(export, env=barswarm_v0.parallel_env(n_bars=4, observed_neighbors=2))


def test_compare_puts_the_benchmarl_policy_in_the_table(trained, tmp_path, capsys):
    _, _, export = trained
    out = tmp_path / "cmp"
    argv = ["--models", str(export), "--names", "mappo_tiny", "--baselines", "expert", "--episodes", "2"]
    assert compare.main([*argv, "--seed", "1000", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["policies"]) == ["mappo_tiny", "expert"]
    episodes = summary["policies"]["mappo_tiny"]["episodes"]
    assert [e["seed"] for e in episodes] == [1000, 1001]
    assert all(np.isfinite(e["j_reduction"]) for e in episodes)
    header = (out / "summary.md").read_text().splitlines()[0]
    assert "mappo_tiny" in header and "expert" in header
    # its training seeds are refused as evaluation seeds
    assert compare.main([*argv, "--seed", "0", "--out", str(tmp_path / "no"), "--no-progress"]) == 2
    assert "overlap the training seeds 0..1" in capsys.readouterr().err


@pytest.mark.parametrize("model", ["deepsets", "gnn"])
def test_deepsets_and_gnn_models_build_on_barswarm(model, tmp_path):
    """The docs' DeepSets/GNN set-ups: BenchMARL builds IPPO with these models on the task, and it acts.

    DeepSets pools over each bar's neighbour slots (``neighbor_sets=True``, actor and critic);
    the GNN passes messages between the bars (BenchMARL's default full graph).
    """
    task = tiny_task()
    if model == "deepsets":
        task.config["neighbor_sets"] = True
        actor = critic = DeepsetsConfig.get_from_yaml()
    else:
        require("torch_geometric")  # the gnn extra: skipped where it is not installed, failed where broken
        actor, critic = GnnConfig.get_from_yaml(), MlpConfig.get_from_yaml()
    experiment = Experiment(
        task=task,
        algorithm_config=IppoConfig.get_from_yaml(),
        model_config=actor,
        critic_model_config=critic,
        seed=0,
        config=tiny_config(tmp_path, evaluation=False),
    )
    td = experiment.test_env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        action = experiment.policy(td)[GROUP, "action"]
    assert action.shape == (TINY["evaluation_episodes"], 3, 3) and torch.isfinite(action).all()
    export = export_policy(experiment, tmp_path / "export")
    policy = load_benchmarl_policy(export, env=barswarm_v0.parallel_env(config=task.env_config()))
    obs = td[GROUP, "observation"][0].numpy()
    acted = policy({f"bar_{k}": obs[k] for k in range(3)})
    np.testing.assert_allclose(np.stack([acted[f"bar_{k}"] for k in range(3)]), action[0].numpy(), rtol=1e-5)
    experiment.close()


# ------------------------------------------------------------------ command line
def _cli(*args, cwd):
    cmd = [sys.executable, "-m", "training.benchmarl_run", *args]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=HANG_TIMEOUT)


def test_the_console_script_finds_the_config_as_python_m_does(tmp_path):
    # barswarm-benchmarl calls training.benchmarl.run:main from an import (its module is not __main__):
    # Hydra must find training/benchmarl/conf that way too, and compose the same job
    code = (
        "import sys; from training.benchmarl.run import main; "
        "sys.argv = ['barswarm-benchmarl', 'algorithm=ippo', 'task=barswarm/paper_experiment', '--cfg', 'job']; main()"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    script = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=HANG_TIMEOUT
    )
    assert script.returncode == 0, script.stderr[-2000:]
    module = _cli("algorithm=ippo", "task=barswarm/paper_experiment", "--cfg", "job", cwd=tmp_path)
    assert module.returncode == 0, module.stderr[-2000:]
    assert "export_dir: null" in script.stdout and script.stdout == module.stdout


def test_cli_runs_ippo_and_exports(tmp_path):
    overrides = [f"experiment.{k}={v}" for k, v in TINY.items() if k not in ("loggers", "render")]
    overrides[0] = "experiment.max_n_frames=100"
    proc = _cli(
        "algorithm=ippo",
        "task=barswarm/paper_experiment",
        f"task.max_cycles={MAX_CYCLES}",
        *overrides,
        f"hydra.run.dir={tmp_path / 'run'}",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    export = next((tmp_path / "run").glob("ippo_paper_experiment_mlp_*/barswarm_policy"))
    assert read_run_config(export)["algo"] == "ippo"
    assert is_benchmarl_run(export.parent)  # the experiment folder works for training.compare too
    assert next((tmp_path / "run").rglob("eval_barswarm_diameter.csv")).is_file()


def test_cli_bad_task_field_is_one_line(tmp_path):
    proc = _cli("algorithm=mappo", "task=barswarm/paper_simulation", "task.max_cycles=-1", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "max_cycles" in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    "model",
    [{"name": "gnn"}, {"layers": {"l1": {"name": "mlp"}, "l2": {"name": "gnn"}}, "intermediate_sizes": [8]}],
    ids=["gnn", "layers-with-gnn"],
)
def test_asking_for_the_gnn_without_torch_geometric_names_the_missing_library(model, monkeypatch):
    """The GNN is optional (the gnn extra): without torch_geometric, asking for it is one clear error."""
    import importlib.util

    from training.benchmarl.run import check_model_libraries

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "torch_geometric" else real_find_spec(name, *a)
    )
    cfg = {"model": model, "critic_model": {"name": "mlp"}}
    with pytest.raises(ValueError, match=r"model: the 'gnn' model needs torch_geometric, .*\.\[gnn\]"):
        check_model_libraries(cfg)
    check_model_libraries({"model": {"name": "mlp"}, "critic_model": {"name": "deepsets"}})  # others need nothing
