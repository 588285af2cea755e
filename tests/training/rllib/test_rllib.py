"""Ray RLlib scale-out: training.rllib_train (PPO, one shared policy), training.rllib.policy, compare.

Skipped only when the ``rllib`` extra (Ray) is not installed. One module fixture starts
a local Ray with 2 CPUs, trains 2 iterations with 1 env runner on 3 bars, checkpoints
after each, and shuts Ray down; the other tests read what it wrote.
"""

import csv
import json
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from tests.support.optional import require

ray = require("ray")

import training  # noqa: E402
from barswarm_env import barswarm_v0  # noqa: E402
from baselines.evaluation.episode import run_episode  # noqa: E402
from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from training import compare  # noqa: E402
from training.rllib import train as rllib_train  # noqa: E402
from training.rllib.policy import (  # noqa: E402
    RLlibPolicy,
    is_rllib_checkpoint,
    load_rllib_policy,
    read_run_config,
)

SMALL = [
    "--n-bars", "3",
    "--env", "max_cycles=50",
    "--train-batch-size", "100",
    "--minibatch-size", "100",
    "--num-epochs", "2",
    "--num-env-runners", "1",
    "--metrics-window", "5",
]  # fmt: skip


def _rows(out) -> list[dict]:
    with (out / "metrics.csv").open() as fh:
        return list(csv.DictReader(fh))


def _stack(actions: dict, agents) -> np.ndarray:
    return np.stack([actions[a] for a in agents])


def _module_mean(module, obs: np.ndarray) -> np.ndarray:
    """Oracle: the Gaussian mean is the first half of the module's action-distribution inputs, clipped."""
    import torch

    with torch.no_grad():
        out = module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)})
    inputs = out["action_dist_inputs"].numpy()
    return np.clip(inputs[:, : inputs.shape[1] // 2], -1.0, 1.0)


@pytest.fixture(scope="module")
def rllib_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rllib") / "run"
    args = rllib_train.parse_args([*SMALL, "--iterations", "2", "--checkpoint-freq", "1", "--out", str(out)])
    config = rllib_train.validate(args)
    env = barswarm_v0.parallel_env(config=config)
    obs, _ = env.reset(seed=1000)
    probe = _stack(obs, env.agents)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        algo = rllib_train.build_algorithm(args, config)
        try:
            result = rllib_train.train(args, config, algo)
            live = _module_mean(algo.get_module(rllib_train.POLICY_ID), probe)
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    return SimpleNamespace(out=out, result=result, config=config, probe=probe, live=live)


# ---------------------------------------------------------------- training run
def test_run_writes_config_checkpoints_and_metrics(rllib_run):
    out = rllib_run.out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["library"] == "rllib" and cfg["algo"] == "ppo" and cfg["status"] == "done"
    assert cfg["env"]["n_bars"] == 3 and cfg["env"]["max_cycles"] == 50
    assert cfg["observation"] == {"size": 4 + 7 * 2, "n_slots": 2, "own_size": 4, "scenario_blocks": {}}
    assert {"ray", "torch", "gymnasium", "pettingzoo", "barswarm"} <= set(cfg["versions"])
    assert cfg["hyperparameters"]["train_batch_size_per_learner"] == 100
    assert cfg["checkpoints"] == ["checkpoints/iter_000001", "checkpoints/iter_000002"]
    assert rllib_run.result.checkpoint == (out / "checkpoints" / "iter_000002").resolve()
    for rel in cfg["checkpoints"]:
        assert (out / rel / "rllib_checkpoint.json").is_file()
        assert json.loads((out / rel / "config.json").read_text())["env"] == cfg["env"]

    rows = _rows(out)
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    assert [int(r["env_steps_total"]) for r in rows] == [100, 200]
    for r in rows:
        assert int(r["env_steps"]) == 100 and int(r["agent_steps"]) == 300 and int(r["episodes"]) >= 1
        assert float(r["env_steps_per_s"]) > 0
        assert float(r["agent_return_mean"]) == pytest.approx(float(r["episode_return_mean"]) / 3)
        m = {k: float(r[k]) for k in rllib_train.SWARM_METRICS}
        assert all(np.isfinite(v) for v in m.values()), m
        assert m["j_reduction"] < 1 and m["final_diameter"] > 0 and m["collisions"] >= 0
        assert 0 <= m["final_polar_order"] <= 1


def test_swarm_metrics_are_read_from_the_final_state(rllib_run):
    # The potential reward of all bars telescopes to J_0 - J_end minus 2 * penalty per contact, so the
    # callback's J_0 - J_end and collisions must reproduce RLlib's own episode return (same episodes,
    # same window). A callback that read the env after its auto-reset would not.
    penalty = rllib_run.config.collision_penalty
    for r in _rows(rllib_run.out):
        expected = float(r["lyapunov_drop"]) - 2 * penalty * float(r["collisions"])
        assert float(r["episode_return_mean"]) == pytest.approx(expected, rel=1e-4, abs=1e-6)


def test_run_records_the_seed_range_of_its_episodes(rllib_run):
    # one env runner, one sub-env: its episodes start from 1e6, 1e6 + 1, ... (training.core.seeds)
    cfg = json.loads((rllib_run.out / "config.json").read_text())
    ((lo, hi),) = cfg["training_seeds"]["rollouts"]
    finished = sum(int(r["episodes"]) for r in _rows(rllib_run.out))
    assert lo == 1_000_000 and hi - lo + 1 in (finished, finished + 1)  # + the one running at the end
    in_checkpoint = json.loads((rllib_run.result.checkpoint / "config.json").read_text())
    assert in_checkpoint["training_seeds"] == cfg["training_seeds"]


@pytest.mark.filterwarnings("ignore:.*Overriding environment rllib-multi-agent-env-v0")
def test_every_episode_of_every_runner_and_sub_env_starts_from_its_own_seed():
    """Through RLlib's own env creation (EnvContext, make_vec, the vector env's seeded first reset,
    on_environment_created): env runners 1 and 2 of a 2-runner config, 2 sub-envs each, built in this
    process. RLlib's own seeds (seed + worker_index + i) made sub-env 1 of runner 1 and sub-env 0 of
    runner 2 replay the same episodes."""
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    from training.core.seeds import episode_seed

    argv = ["--n-bars", "3", "--env", "max_cycles=5", "--num-env-runners", "2", "--num-envs-per-env-runner", "2"]
    args = rllib_train.parse_args([*argv, "--train-batch-size", "20", "--minibatch-size", "20", "--seed", "4"])
    config = rllib_train.validate(args)
    rllib_train.register()
    ppo = rllib_train.ppo_config(args, config)
    ppo.validate()
    agents = barswarm_v0.parallel_env(config=config).possible_agents
    starts = []
    for worker in (1, 2):
        runner = MultiAgentEnvRunner(config=ppo, worker_index=worker)
        try:
            # 12 steps per sub-env: episodes of 5, 5 and a started third one
            episodes = runner.sample(num_timesteps=24, random_actions=True)
        finally:
            runner.stop()
        firsts = [e.get_observations(0) for e in episodes if e.env_t_started == 0]
        starts += [np.stack([obs[a] for a in agents]).astype(np.float32).tobytes() for obs in firsts]
    assert len(starts) == 2 * 2 * 3 and len(set(starts)) == len(starts)
    # oracle: a fresh env reset with the documented seed of each (copy, episode) gives those very starts
    env = barswarm_v0.parallel_env(config=config)
    expected = set()
    for slot, episode in [(slot, e) for slot in range(4) for e in range(3)]:
        obs, _ = env.reset(seed=episode_seed(5_000_000, slot, episode, 4))
        expected.add(np.stack([obs[a] for a in agents]).astype(np.float32).tobytes())
    assert set(starts) == expected


# ---------------------------------------------------------------------- loading
def test_checkpoint_loads_as_the_trained_deterministic_policy(rllib_run):
    env = barswarm_v0.parallel_env(config=rllib_run.config)
    policy = load_rllib_policy(rllib_run.result.checkpoint, env=env)
    assert isinstance(policy, RLlibPolicy)
    # the weights that were training, read back from disk
    np.testing.assert_allclose(policy.act(rllib_run.probe), rllib_run.live, atol=1e-6)
    obs, _ = env.reset(seed=1000)
    for _ in range(20):
        actions = policy(obs)
        assert set(actions) == set(env.agents)
        stacked = _stack(actions, env.agents)
        assert stacked.dtype == np.float32 and stacked.shape == (3, 3)
        assert np.isfinite(stacked).all() and np.abs(stacked).max() <= 1.0
        np.testing.assert_array_equal(stacked, _stack(policy(obs), env.agents))
        obs, *_ = env.step(actions)


def test_run_directory_and_training_load_policy_use_the_latest_checkpoint(rllib_run):
    out, probe = rllib_run.out, rllib_run.probe
    latest = load_rllib_policy(out).act(probe)
    np.testing.assert_array_equal(training.load_policy(out).act(probe), latest)
    np.testing.assert_array_equal(training.load_policy(rllib_run.result.checkpoint).act(probe), latest)
    first = load_rllib_policy(out / "checkpoints" / "iter_000001").act(probe)
    assert not np.array_equal(first, latest)  # a PPO update happened in between
    assert read_run_config(out)["env"] == read_run_config(out / "checkpoints" / "iter_000001")["env"]


def test_layout_mismatch_is_refused_in_one_line(rllib_run):
    with pytest.raises(ValueError) as err:
        load_rllib_policy(rllib_run.out, env=barswarm_v0.parallel_env(n_bars=5))
    message = str(err.value)
    assert "\n" not in message and "size 18" in message and "size 32" in message


def test_rllib_checkpoint_detection(rllib_run, tmp_path):
    assert is_rllib_checkpoint(rllib_run.out) and is_rllib_checkpoint(rllib_run.result.checkpoint)
    (tmp_path / "config.json").write_text(json.dumps({"algo": "ppo"}))  # an SB3 run's config
    assert not is_rllib_checkpoint(tmp_path) and not is_rllib_checkpoint(tmp_path / "config.json")


# ---------------------------------------------------------------- comparison
def test_compare_evaluates_rllib_next_to_the_expert(rllib_run, tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["--models", str(rllib_run.out), "--baselines", "expert", "--episodes", "2", "--out", str(out)]
    assert compare.main([*argv, "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "| run " in table and "expert" in table
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["policies"]) == {"run", "expert"}
    assert summary["env"]["n_bars"] == 3 and summary["env"]["max_cycles"] == 50  # the run's env, from config.json
    # oracle: the evaluation rollout of the loaded policy on the same seed
    env = barswarm_v0.parallel_env(config=rllib_run.config)
    record = run_episode(env, load_rllib_policy(rllib_run.out, env=env), 1000)
    first = summary["policies"]["run"]["episodes"][0]
    assert first["seed"] == 1000 and first["j_reduction"] == pytest.approx(record.summary["j_reduction"])


def test_compare_refuses_the_rllib_training_seeds(rllib_run, tmp_path, capsys):
    argv = ["--models", str(rllib_run.out), "--baselines", "none", "--seed", "1000000", "--episodes", "2"]
    assert compare.main([*argv, "--out", str(tmp_path / "cmp"), "--no-progress"]) == 2
    assert "overlap the training seeds" in capsys.readouterr().err


# ----------------------------------------------------------------- command line
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--env", "n_barz=3"], "unknown config field 'n_barz'; did you mean 'n_bars'?"),
        (["--env", "max_cycles"], "expected KEY=VALUE"),
        (["--minibatch-size", "5000"], "--minibatch-size=5000 is invalid"),
        (["--shield-penalty", "1"], "--shield-penalty=1.0 needs --shield"),
        (["--shield", "--shield-penalty", "-2"], "--shield-penalty=-2.0 is invalid: must be >= 0"),
        (["--shield", "--shield-setting", "margin=-1"], "ShieldSettings.margin=-1.0 is invalid"),
    ],
)
def test_cli_misuse_is_one_line_without_starting_ray(args, message, tmp_path):
    out = tmp_path / "never"
    proc = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("barswarm-rllib: error: ") and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


def test_benchmark_prints_env_steps_per_second_for_each_runner_count(capsys):
    from benchmarks import bench_rllib

    argv = [*SMALL, "--benchmark-runners", "1,2", "--benchmark-iterations", "1", "--num-cpus", "2"]
    assert bench_rllib.main(argv) == 0
    assert not ray.is_initialized()  # the local Ray it started is shut down
    report = json.loads(capsys.readouterr().out)
    assert [r["num_env_runners"] for r in report["results"]] == [1, 2]
    for r in report["results"]:
        assert r["env_steps"] == 100 and r["train_env_steps_per_s"] > 0 and r["sample_env_steps_per_s"] > 0
        assert r["sample_env_steps"] >= 100
    assert report["results"][0]["train_speedup"] == 1.0


def test_the_trainer_points_the_benchmark_options_to_benchmarks_bench_rllib(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", "--benchmark-runners", "1,2", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 2 and "benchmarks.bench_rllib" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_same_seed_and_hash_seed_repeat_bit_for_bit(tmp_path):
    # RLlib orders agents through Python sets: with PYTHONHASHSEED fixed, two runs (sampling and a PPO update)
    # give identical metrics; without it they differed from the first iteration (measured).
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    rows = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        argv = [sys.executable, "-m", "training.rllib_train", *SMALL, "--iterations", "2", "--out", str(out)]
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=HANG_TIMEOUT, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert json.loads((out / "config.json").read_text())["pythonhashseed"] == "0"
        rows.append([{k: v for k, v in r.items() if k not in ("seconds", "env_steps_per_s")} for r in _rows(out)])
    assert rows[0] == rows[1]


# ------------------------------------------------------------- resume, SIGINT
def _copy_run(rllib_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(rllib_run.out, run)
    return run


def test_resume_continues_metrics_checkpoints_and_seeds(rllib_run, tmp_path):
    run = _copy_run(rllib_run, tmp_path)
    before = json.loads((run / "config.json").read_text())
    with (run / "metrics.csv").open("a") as fh:  # an iteration after the last checkpoint: redone on resume
        fh.write("3" + ",0" * (len(rllib_train.METRICS_FIELDS) - 1) + "\n")
    argv = [sys.executable, "-m", "training.rllib_train", "--resume", "--out", str(run), "--iterations", "3"]
    proc = subprocess.run([*argv, "--num-cpus", "2"], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = _rows(run)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert [int(r["env_steps_total"]) for r in rows] == [100, 200, 300]  # RLlib's counters were restored
    assert float(rows[2]["env_steps_per_s"]) > 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["iterations"] == 3
    assert cfg["checkpoints"] == [*before["checkpoints"], "checkpoints/iter_000003"]
    assert [s["resumed"] for s in cfg["segments"]] == [False, True]
    (first_lo, first_hi), (lo, hi) = cfg["training_seeds"]["rollouts"]
    assert [first_lo, first_hi] == before["training_seeds"]["rollouts"][0]
    finished = int(rows[2]["episodes"])
    assert lo == first_hi + 1 and hi - lo + 1 in (finished, finished + 1)  # the resumed segment: fresh episodes
    resumed = load_rllib_policy(run).act(rllib_run.probe)
    assert not np.array_equal(resumed, load_rllib_policy(run / "checkpoints" / "iter_000002").act(rllib_run.probe))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ([], "already holds a run: continue it with --resume, or start afresh with --overwrite"),
        (["--resume", "--iterations", "2"], "already reaches --iterations 2; raise --iterations"),
        (["--resume", "--iterations", "5", "--lr", "0.1"], "cannot change --lr"),
    ],
)
def test_run_directory_misuse_is_one_line_without_starting_ray(rllib_run, tmp_path, extra, message):
    run = _copy_run(rllib_run, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", *SMALL, "--out", str(run), *extra],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", "--resume", "--out", str(tmp_path / "empty")],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 2 and "nothing to resume" in proc.stderr


def test_sigint_stops_at_an_iteration_with_a_checkpoint_that_resume_continues(tmp_path, interruptible):
    """Ctrl-C (sent to the process group, as a terminal does) ends the running iteration, checkpoints, exits 130."""
    import signal
    import time

    run = tmp_path / "run"
    argv = [sys.executable, "-m", "training.rllib_train", *SMALL, "--iterations", "1000", "--checkpoint-freq", "500"]
    argv += ["--num-cpus", "2", "--out", str(run)]
    proc = interruptible(argv)
    deadline = time.monotonic() + HANG_TIMEOUT
    while time.monotonic() < deadline and not ((run / "metrics.csv").exists() and len(_rows(run)) >= 1):
        time.sleep(0.5)
    assert proc.poll() is None, proc.communicate()[1][-2000:]
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=HANG_TIMEOUT)
    assert proc.returncode == 130, err[-2000:]
    assert "stopping after this iteration" in err and "--resume" in err and "Traceback" not in err
    cfg = json.loads((run / "config.json").read_text())
    done = cfg["iterations"]
    assert cfg["status"] == "interrupted" and cfg["latest_checkpoint"] == f"checkpoints/iter_{done:06d}"
    assert [int(r["iteration"]) for r in _rows(run)] == list(range(1, done + 1))
    argv = [sys.executable, "-m", "training.rllib_train", "--resume", "--out", str(run), "--num-cpus", "2"]
    proc = subprocess.run([*argv, "--iterations", str(done + 1)], capture_output=True, text=True, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((run / "config.json").read_text())["status"] == "done"
    assert [int(r["iteration"]) for r in _rows(run)] == list(range(1, done + 2))
