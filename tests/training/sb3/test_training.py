"""SB3 training stack: parameter-sharing VecEnv, train/resume CLI, load_policy, BC, compare, shipped model."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")
require("torch")

from barswarm_env import barswarm_v0, make_config  # noqa: E402
from baselines.evaluation.episode import run_episode  # noqa: E402
from tests.support.hang import HANG_TIMEOUT, run_module  # noqa: E402
from training import PRETRAINED_MLP_DIR, load_policy  # noqa: E402
from training.sb3.vec_env import BarSwarmVecEnv  # noqa: E402

SMALL = {"scenario": "paper_simulation", "n_bars": 4, "max_cycles": 6}


def _stack(obs_dict, agents):
    return np.stack([obs_dict[a] for a in agents])


# ----------------------------------------------------------------- adapter
def test_adapter_spaces_shapes_dtypes():
    venv = BarSwarmVecEnv(n_envs=3, seed=0, **SMALL)
    env = barswarm_v0.parallel_env(**SMALL)
    assert venv.num_envs == 3 * 4
    assert venv.observation_space == env.observation_space("bar_0")
    assert venv.action_space == env.action_space("bar_0")
    obs = venv.reset()
    assert obs.shape == (12, env.unwrapped.obs_layout.size) and obs.dtype == np.float32
    obs, rewards, dones, infos = venv.step(np.zeros((12, 3), dtype=np.float32))
    assert obs.shape == (12, env.unwrapped.obs_layout.size) and obs.dtype == np.float32
    assert rewards.shape == (12,) and rewards.dtype == np.float32
    assert dones.shape == (12,) and dones.dtype == bool and not dones.any()
    assert len(infos) == 12 and all("new_contacts" in i for i in infos)
    with pytest.raises(ValueError, match=r"expected \(12, 3\)"):
        venv.step(np.zeros((4, 3)))


@pytest.mark.parametrize("n_workers", [0, 1])
def test_adapter_matches_the_parallel_env_and_auto_resets(n_workers):
    """Slot m*N+k is bar_k of copy m; copy m's episode e starts from seed + m + e*M (copy 1 in a worker)."""
    m_copies, seed, n = 2, 7, SMALL["n_bars"]
    venv = BarSwarmVecEnv(n_envs=m_copies, seed=seed, n_workers=n_workers, **SMALL)
    refs = [barswarm_v0.parallel_env(**SMALL) for _ in range(m_copies)]
    agents = refs[0].possible_agents
    obs = venv.reset()
    for m, ref in enumerate(refs):
        ref_obs, _ = ref.reset(seed=seed + m)
        np.testing.assert_array_equal(obs[m * n : (m + 1) * n], _stack(ref_obs, agents))
    rng = np.random.default_rng(0)
    returns = np.zeros(venv.num_envs)
    for t in range(SMALL["max_cycles"]):
        actions = rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        returns += rewards
        for m, ref in enumerate(refs):
            rows = slice(m * n, (m + 1) * n)
            ref_obs, ref_rew, _, ref_trunc, _ = ref.step(dict(zip(agents, actions[rows])))
            np.testing.assert_allclose(rewards[rows], [ref_rew[a] for a in agents], rtol=1e-6)
            last = t == SMALL["max_cycles"] - 1
            assert dones[rows].all() == last and dones[rows].any() == last
            if not last:
                np.testing.assert_array_equal(obs[rows], _stack(ref_obs, agents))
                continue
            assert all(ref_trunc.values())
            for k, a in enumerate(agents):
                info = infos[m * n + k]
                np.testing.assert_array_equal(info["terminal_observation"], ref_obs[a])
                assert info["TimeLimit.truncated"] is True
                assert info["episode"]["l"] == SMALL["max_cycles"]
                assert info["episode"]["r"] == pytest.approx(returns[m * n + k], rel=1e-5)
            # auto-reset: the copy's next episode, seed + m + 1 * M
            fresh, _ = ref.reset(seed=seed + m + m_copies)
            np.testing.assert_array_equal(obs[rows], _stack(fresh, agents))
    assert venv.seeds_used == (seed, seed + 2 * m_copies - 1)
    venv.close()


def test_adapter_is_deterministic_and_reseedable():
    def rollout(venv, steps=8):
        out = [venv.reset()]
        rng = np.random.default_rng(1)
        for _ in range(steps):
            out.append(venv.step(rng.uniform(-1, 1, (venv.num_envs, 3)))[0])
        return np.array(out)

    a = rollout(BarSwarmVecEnv(n_envs=2, seed=3, **SMALL))
    b = rollout(BarSwarmVecEnv(n_envs=2, seed=3, **SMALL))
    c = rollout(BarSwarmVecEnv(n_envs=2, seed=4, **SMALL))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], c[0])
    venv = BarSwarmVecEnv(n_envs=2, seed=4, **SMALL)
    venv.seed(3)
    np.testing.assert_array_equal(rollout(venv), a)


def test_adapter_attribute_api():
    from stable_baselines3.common.vec_env import VecCheckNan

    venv = BarSwarmVecEnv(n_envs=2, seed=0, **SMALL)
    assert venv.get_attr("render_mode") == [None] * 8
    assert venv.get_attr("possible_agents", indices=[5])[0][1] == "bar_1"
    venv.set_attr("tag", "x", indices=[4])
    assert venv.get_attr("tag", indices=4) == ["x"] and not hasattr(venv.envs[0], "tag")
    venv.reset()
    metrics = venv.env_method("swarm_metrics", indices=[0, 1, 4])
    assert len(metrics) == 3 and metrics[0] is metrics[1] and metrics[0] is not metrics[2]
    assert venv.env_is_wrapped(object) == [False] * 8
    checked = VecCheckNan(venv, raise_exception=True)
    checked.reset()
    for _ in range(8):
        checked.step(np.random.default_rng(0).uniform(-1, 1, (8, 3)))
    with pytest.raises(ValueError, match="n_envs"):
        BarSwarmVecEnv(n_envs=0)


def test_adapter_renders_one_tile_per_copy():
    require("pygame")
    venv = BarSwarmVecEnv(n_envs=2, seed=0, render_mode="rgb_array", render_size=64, **SMALL)
    venv.reset()
    image = venv.render()
    assert image.shape == (128, 64, 3) and image.std() > 0


def test_action_cost_subtracts_squared_clipped_action():
    from training.sb3.vec_env import ActionCost

    plain, costly = (
        BarSwarmVecEnv(n_envs=1, seed=0, **SMALL),
        ActionCost(BarSwarmVecEnv(n_envs=1, seed=0, **SMALL), 0.1),
    )
    plain.reset(), costly.reset()
    actions = np.tile(np.array([[0.5, -2.0, 0.0]], dtype=np.float32), (4, 1))  # clipped to (0.5, -1, 0)
    _, r_plain, _, _ = plain.step(actions)
    _, r_cost, _, _ = costly.step(actions)
    np.testing.assert_allclose(r_cost, r_plain - 0.1 * 1.25, rtol=1e-6)


def test_supersuit_route_trains_ppo():
    require("supersuit")
    from stable_baselines3 import PPO

    from training.sb3.vec_env import make_supersuit_vec_env

    venv = make_supersuit_vec_env(2, seed=0, scenario="paper_simulation", n_bars=3, max_cycles=20)
    assert venv.num_envs == 6
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=600)
    assert model.num_timesteps >= 600
    assert len(model.ep_info_buffer) > 0  # VecMonitor episodes
    obs = venv.reset()
    _, _, dones, infos = venv.step(np.zeros((6, 3)))
    assert obs.shape == (6, barswarm_v0.parallel_env(n_bars=3).unwrapped.obs_layout.size)


# ----------------------------------------------------------- train CLI
SMOKE_ENV = ["--n-bars", "4", "--env", "max_cycles=40"]
SMOKE = [
    *SMOKE_ENV,
    *("--n-envs", "2", "--n-steps", "32", "--batch-size", "128", "--n-epochs", "2"),
    *("--checkpoint-freq", "1000", "--eval-freq", "1000", "--eval-episodes", "1", "--seed", "0"),
]
SMOKE_BC = ("--bc-warmstart", "2", "--bc-epochs", "2", "--bc-value-epochs", "1")


def _train(*args):
    return run_module("training.train", *args)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("train") / "run"
    proc = _train(*SMOKE, *SMOKE_BC, "--total-timesteps", "2000", "--out", str(out))  # with SB3's progress bar
    assert proc.returncode == 0, proc.stderr
    return out


def test_smoke_run_writes_model_and_config(smoke_run):
    for name in ("model.zip", "config.json", "vecnormalize.pkl", "vecnormalize.json", "eval_history.csv"):
        assert (smoke_run / name).is_file(), name
    for zip_path in (smoke_run / "checkpoints").glob("model_*_steps.zip"):  # statistics beside every checkpoint
        steps = zip_path.name.split("_")[1]
        for suffix in ("pkl", "json"):
            assert (smoke_run / "checkpoints" / f"model_vecnormalize_{steps}_steps.{suffix}").is_file()
    cfg = json.loads((smoke_run / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["algo"] == "ppo" and cfg["seed"] == 0
    assert make_config(**cfg["env"]).to_dict() == cfg["env"]
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    assert cfg["env"]["n_bars"] == 4 and cfg["env"]["max_cycles"] == 40
    layout = env.unwrapped.obs_layout
    assert cfg["observation"] == {"size": layout.size, "n_slots": 3, "own_size": layout.own_size, "scenario_blocks": {}}
    assert set(cfg["versions"]) >= {"barswarm", "stable_baselines3", "torch", "pettingzoo", "gymnasium", "pymunk"}
    assert cfg["hyperparameters"]["n_steps"] == 32 and cfg["timesteps"] >= 2000
    ((lo, hi),) = cfg["training_seeds"]["rollouts"]
    assert lo == 1_000_000 and hi >= lo
    assert cfg["training_seeds"]["demonstrations"] == [500_000, 500_001]
    bc = json.loads((smoke_run / "bc.json").read_text())
    assert bc["episodes"] == 2 and bc["val_loss_after"] < bc["val_loss_before"]
    assert list((smoke_run / "checkpoints").glob("model_*_steps.zip"))
    assert list((smoke_run / "tb").rglob("events.out.tfevents.*"))
    rows = list(csv.DictReader((smoke_run / "eval_history.csv").open()))
    assert len(rows) >= 2 and int(rows[-1]["timesteps"]) == cfg["timesteps"]
    assert {"j_reduction", "final_diameter", "collisions", "final_polar_order"} <= set(rows[0])


def test_load_policy_round_trip_matches_sb3_and_training_eval(smoke_run):
    """load_policy == SB3's own PPO.load + VecNormalize.load; it replays the last training evaluation."""
    import pickle

    from stable_baselines3 import PPO

    cfg = json.loads((smoke_run / "config.json").read_text())
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    policy = load_policy(smoke_run, env=env)
    same = load_policy(smoke_run / "model.zip")
    obs, _ = env.reset(seed=5)
    stacked = _stack(obs, env.possible_agents)
    a = policy(obs)
    assert all(v.shape == (3,) and v.dtype == np.float32 for v in a.values())
    np.testing.assert_array_equal(_stack(a, env.possible_agents), _stack(same(obs), env.possible_agents))
    model = PPO.load(smoke_run / "model.zip", device="cpu")
    with (smoke_run / "vecnormalize.pkl").open("rb") as fh:
        norm = pickle.load(fh)
    expected, _ = model.predict(norm.normalize_obs(stacked), deterministic=True)
    np.testing.assert_array_equal(_stack(a, env.possible_agents), expected)
    last = list(csv.DictReader((smoke_run / "eval_history.csv").open()))[-1]
    replay = run_episode(env, policy, cfg["eval_seeds"][0]).summary
    assert replay["j_reduction"] == pytest.approx(float(last["j_reduction"]), rel=1e-6, abs=1e-9)


def test_json_statistics_restore_what_the_pickle_restores(smoke_run):
    """Resuming from vecnormalize JSON gives SB3's VecNormalize.load state (oracle: the pickle), bit for bit."""
    from stable_baselines3.common.vec_env import VecNormalize

    from training.sb3.files import load_vec_normalize

    cfg = json.loads((smoke_run / "config.json").read_text())
    ckpt = smoke_run / "checkpoints"

    def venv():
        return BarSwarmVecEnv(n_envs=2, seed=0, config=make_config(**cfg["env"]))

    for steps in (1000, 2000):
        ours = load_vec_normalize(ckpt / f"model_vecnormalize_{steps}_steps.json", venv())
        sb3 = VecNormalize.load(str(ckpt / f"model_vecnormalize_{steps}_steps.pkl"), venv())
        for key in ("obs_rms", "ret_rms"):
            a, b = getattr(ours, key), getattr(sb3, key)
            np.testing.assert_array_equal(a.mean, b.mean)
            np.testing.assert_array_equal(a.var, b.var)
            assert a.count == b.count
        for key in ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward", "training"):
            assert getattr(ours, key) == getattr(sb3, key), key


class _Touch:
    """Unpickling this creates ``path``: a stand-in for a file that runs code when loaded."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (pathlib.Path(self.path),))


def _craft_run(tmp_path, extra_entry: bool = False, files=("vecnormalize.pkl", "model.zip")):
    """A copy of the shipped MLP run whose vecnormalize.pkl and/or model.zip entries run code when unpickled."""
    import base64
    import pickle
    import shutil
    import zipfile

    run = tmp_path / "crafted"
    shutil.copytree(PRETRAINED_MLP_DIR, run)
    marker = tmp_path / "code_ran"
    if "vecnormalize.pkl" in files:
        (run / "vecnormalize.pkl").write_bytes(pickle.dumps(_Touch(marker)))
    if "model.zip" not in files:
        return run, marker
    with zipfile.ZipFile(PRETRAINED_MLP_DIR / "model.zip") as src:
        members = {n: src.read(n) for n in src.namelist()}
    data = json.loads(members["data"])
    payload = {":type:": "<class 'gymnasium.spaces.box.Box'>"}
    payload[":serialized:"] = base64.b64encode(pickle.dumps(_Touch(marker))).decode()
    data["observation_space"] = payload
    if extra_entry:
        data["something_else"] = payload
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(run / "model.zip", "w") as dst:
        for name, blob in members.items():
            dst.writestr(name, blob)
    return run, marker


@pytest.mark.parametrize("files", [("vecnormalize.pkl",), ("model.zip",), ("vecnormalize.pkl", "model.zip")])
def test_load_policy_unpickles_nothing_from_the_run_files(tmp_path, files):
    """Issue 12 item 15: crafted vecnormalize.pkl and model.zip entries would run code; load_policy runs none."""
    run, marker = _craft_run(tmp_path, files=files)
    cfg = json.loads((PRETRAINED_MLP_DIR / "config.json").read_text())
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    try:
        crafted = load_policy(run, env=env)
    finally:
        assert not marker.exists(), f"loading ran code carried by {files}"
    shipped = load_policy(PRETRAINED_MLP_DIR, env=env)
    obs, _ = env.reset(seed=1000)
    np.testing.assert_array_equal(_stack(crafted(obs), env.agents), _stack(shipped(obs), env.agents))


def test_load_policy_refuses_an_unknown_pickled_entry(tmp_path):
    run, marker = _craft_run(tmp_path, extra_entry=True)
    with pytest.raises(ValueError, match="carries a pickled 'something_else'"):
        load_policy(run)
    assert not marker.exists()


def test_layout_mismatch_is_refused_in_one_line(smoke_run, tmp_path):
    from training.core.layout import LayoutMismatchError

    with pytest.raises(LayoutMismatchError) as err:
        load_policy(smoke_run, env=barswarm_v0.parallel_env(n_bars=6))
    message = str(err.value)
    assert "expects observations of size" in message and "\n" not in message
    proc = subprocess.run(
        [sys.executable, "-m", "training.compare", "--models", str(smoke_run), "--episodes", "1"]
        + ["--env", "n_bars=6", "--out", str(tmp_path), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    err_line = proc.stderr.strip()
    assert proc.returncode == 2 and "expects observations of size" in err_line
    assert "\n" not in err_line and "Traceback" not in err_line


def test_resume_continues_from_the_latest_checkpoint(smoke_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    before = json.loads((run / "config.json").read_text())
    rows_before = len(list(csv.DictReader((run / "eval_history.csv").open())))
    proc = _train("--resume", "--out", str(run), "--total-timesteps", "3500", "--no-progress-bar")
    assert proc.returncode == 0, proc.stderr
    assert "resuming" in proc.stdout and "model_2000_steps.zip" in proc.stdout
    after = json.loads((run / "config.json").read_text())
    assert after["timesteps"] >= 3500 > before["timesteps"]
    assert [s["resumed"] for s in after["segments"]] == [False, True]
    first, second = after["training_seeds"]["rollouts"]
    assert second[0] > first[1]  # fresh training seeds
    assert len(list(csv.DictReader((run / "eval_history.csv").open()))) > rows_before
    steps = sorted(int(p.name.split("_")[1]) for p in (run / "checkpoints").glob("model_*_steps.zip"))
    assert steps[-1] >= 3000


@pytest.mark.parametrize(
    "args, message",
    [
        (["--algo", "dqn"], "--algo 'dqn' is invalid"),
        (["--env", "n_bar=4"], "did you mean 'n_bars'"),
        (["--env", "n_bars"], "expected KEY=VALUE"),
        (["--n-envs", "0"], "--n-envs=0"),
        (["--n-workers", "8"], "--n-workers=8 is invalid: must be from 0 to --n-envs - 1 = 7"),
        (["--n-workers", "1", "--vec-env", "supersuit"], "needs --vec-env native"),
        (["--total-timesteps", "0"], "0 only with --bc-warmstart"),
        (["--resume"], "no config.json"),
    ],
)
def test_cli_misuse_is_one_line(args, message, tmp_path, capsys):
    from training.sb3.train import main

    assert main([*args, "--out", str(tmp_path / "empty"), "--no-progress-bar"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_training_with_a_worker_process(tmp_path):
    out = tmp_path / "run"
    proc = _train(*SMOKE, "--n-workers", "1", "--total-timesteps", "600", "--out", str(out), "--no-progress-bar")
    assert proc.returncode == 0, proc.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["timesteps"] >= 600
    assert cfg["args"]["n_workers"] == 1


def _break_latest_zip(run):
    path = run / "checkpoints" / "model_2000_steps.zip"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _drop_latest_statistics(run):
    for suffix in ("pkl", "json"):
        (run / "checkpoints" / f"model_vecnormalize_2000_steps.{suffix}").unlink()


@pytest.mark.parametrize("damage, reason", [(_break_latest_zip, "truncated"), (_drop_latest_statistics, "missing")])
def test_resume_falls_back_to_the_newest_complete_checkpoint(smoke_run, tmp_path, damage, reason):
    """Issue 12 item 17: a truncated latest checkpoint, or one without its statistics, is skipped (said on stderr)."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    damage(run)
    proc = _train("--resume", "--out", str(run), "--total-timesteps", "2500", "--no-progress-bar")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "skipping incomplete checkpoint model_2000_steps.zip" in proc.stderr and reason in proc.stderr
    assert "resuming from model_1000_steps.zip" in proc.stderr
    assert "from model_1000_steps.zip (1000 timesteps)" in proc.stdout
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["timesteps"] >= 2500 and len(cfg["segments"]) == 2


def test_resume_without_checkpoint_is_one_line(smoke_run, tmp_path, capsys):
    import shutil

    from training.sb3.train import main

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run, ignore=shutil.ignore_patterns("checkpoints"))
    assert main(["--resume", "--out", str(run), "--total-timesteps", "9000"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no checkpoint" in err and "\n" not in err
    shutil.copytree(smoke_run, tmp_path / "run2")
    assert main(["--resume", "--out", str(tmp_path / "run2"), "--n-envs", "3", "--total-timesteps", "9000"]) == 2
    assert "cannot change --n-envs" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "run2")]) == 2  # a fresh run over an existing one
    assert "already holds a run" in capsys.readouterr().err


def test_overwrite_starts_afresh(smoke_run, tmp_path):
    import shutil

    from training.sb3.train import main

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    (run / "keep.txt").write_text("not a run file")
    assert (
        main(
            [*SMOKE, "--total-timesteps", "256", "--checkpoint-freq", "10000", "--out", str(run)]
            + ["--overwrite", "--no-progress-bar"]
        )
        == 0
    )
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["timesteps"] == 256 and len(cfg["segments"]) == 1 and "bc" not in cfg
    assert not list((run / "checkpoints").glob("*.zip")) and (run / "keep.txt").exists()
    assert [int(r["timesteps"]) for r in csv.DictReader((run / "eval_history.csv").open())] == [0, 256]


def test_sac_trains_and_loads(tmp_path):
    from training.sb3.train import main

    out = tmp_path / "sac"
    args = [*SMOKE_ENV, "--algo", "sac", "--n-envs", "1", "--total-timesteps", "400", "--learning-starts", "100"]
    args += ["--batch-size", "64", "--gradient-steps", "1", "--eval-episodes", "1", "--no-progress-bar"]
    assert main([*args, "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["algo"] == "sac" and cfg["timesteps"] >= 400
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    obs, _ = env.reset(seed=3)
    actions = _stack(load_policy(out, env=env)(obs), env.possible_agents)
    assert np.isfinite(actions).all() and np.abs(actions).max() <= 1.0


@pytest.mark.parametrize("module", ["sb3.train", "rllib.train"])
def test_every_argument_is_documented(module):
    import dataclasses
    import importlib

    from training.core.args_cli import field_docs

    mod = importlib.import_module(f"training.{module}")
    cls = mod.TrainArgs if module == "sb3.train" else mod.RLlibArgs
    docs = field_docs(cls)
    assert set(docs) == {f.name for f in dataclasses.fields(cls)} and all(docs.values())
    help_text = " ".join(mod.build_parser().format_help().split())
    for name, doc in docs.items():
        assert "--" + name.replace("_", "-") in help_text and doc[:30] in help_text


# ---------------------------------------------------------------- compare
def test_compare_writes_table_for_model_and_expert(smoke_run, tmp_path):
    out = tmp_path / "cmp"
    proc = subprocess.run(
        [sys.executable, "-m", "training.compare", "--models", str(smoke_run), "--names", "smoke"]
        + ["--baselines", "expert,idle", "--episodes", "2", "--out", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 0, proc.stderr
    table = (out / "summary.md").read_text().splitlines()
    assert table[0].split("|")[2].strip() == "smoke" and "expert" in table[0]
    labels = [line.split("|")[1].strip() for line in table[2:]]
    for needle in ("j_reduction", "final_diameter", "min_distance", "collision", "contact", "polar", "aggregate"):
        assert any(needle in label for label in labels), needle
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env"]["n_bars"] == 4 and summary["env"]["max_cycles"] == 40  # the model's env
    expert = summary["policies"]["expert"]["aggregate"]["j_reduction"]
    assert expert["ci_low"] <= expert["mean"] <= expert["ci_high"] and expert["n"] == 2
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert {r["policy"] for r in rows} == {"smoke", "expert", "idle"} and len(rows) == 6
    assert (out / "metrics_over_time.png").is_file() and (out / "training_curves.png").is_file()


def test_compare_refuses_training_seeds(smoke_run, tmp_path, capsys):
    from training.compare import main

    for seed in ("1000000", "499999"):  # rollouts from 1e6, demonstrations 500000 and 500001
        assert main(["--models", str(smoke_run), "--seed", seed, "--episodes", "2", "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err.strip()
        assert "overlap the training seeds" in err and "\n" not in err


def test_confidence_interval():
    from baselines.evaluation.aggregate import mean_ci, t_quantile_975

    assert t_quantile_975(1) == pytest.approx(12.706, abs=1e-3)
    assert t_quantile_975(60) == pytest.approx(2.0003, abs=1e-3)
    assert t_quantile_975(1000) == pytest.approx(1.9623, abs=1e-3)
    ci = mean_ci([1.0, 2.0, 3.0, 4.0])  # mean 2.5, s = 1.291, t_3 = 3.182
    assert ci["mean"] == 2.5 and ci["ci_high"] - 2.5 == pytest.approx(3.182 * 1.2910 / 2, rel=1e-3)
    assert mean_ci([1.0, float("inf")])["n"] == 1


# ---------------------------------------------------------- behaviour cloning
def test_behaviour_cloning_beats_an_untrained_network():
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from training.sb3.callbacks import ModelPolicy
    from training.sb3.imitation import collect_demonstrations, warm_start

    config = make_config(scenario="paper_simulation", max_cycles=80)
    demos = collect_demonstrations(config, episodes=6, seed=500_000, noise=0.2)
    assert demos.obs.shape == (6 * 80 * 10, 67) and demos.actions.shape == (6 * 80 * 10, 3)
    assert np.abs(demos.actions).max() <= 1.0 + 1e-6

    def fresh():
        set_random_seed(0)
        venv = VecNormalize(BarSwarmVecEnv(n_envs=1, seed=1_000_000, config=config))
        return PPO("MlpPolicy", venv, device="cpu", n_steps=32, batch_size=64)

    untrained, cloned = fresh(), fresh()
    report = warm_start(cloned, demos, n_agents=10, max_cycles=80, epochs=30, value_epochs=2)
    assert report.val_loss_after < 0.5 * report.val_loss_before
    assert report.value_loss_after < report.value_loss_before
    env = barswarm_v0.parallel_env(config=config)
    j = {
        name: np.mean([run_episode(env, ModelPolicy(m), s).summary["j_reduction"] for s in (1000, 1001)])
        for name, m in (("untrained", untrained), ("cloned", cloned))
    }
    assert j["cloned"] > j["untrained"] + 0.3, j


# ---------------------------------------------------------- shipped model
def test_import_training_stays_light():
    code = (
        "import sys, training, baselines.policies; "
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=HANG_TIMEOUT)


def test_pretrained_mlp_actions_match_sb3s_own_loading():
    """The shipped MLP, loaded without unpickling (vecnormalize.json), acts exactly as SB3's pickle route."""
    import pickle

    from stable_baselines3 import PPO

    from training.sb3.files import ObsNormalizer

    cfg = json.loads((PRETRAINED_MLP_DIR / "config.json").read_text())
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    policy = load_policy(PRETRAINED_MLP_DIR, env=env)
    assert isinstance(policy.obs_normalizer, ObsNormalizer)  # read from vecnormalize.json
    schedules = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    model = PPO.load(PRETRAINED_MLP_DIR / "model.zip", device="cpu", custom_objects=schedules)
    with (PRETRAINED_MLP_DIR / "vecnormalize.pkl").open("rb") as fh:
        norm = pickle.load(fh)
    obs, _ = env.reset(seed=1000)
    for _ in range(25):
        stacked = _stack(obs, env.agents)
        expected, _ = model.predict(norm.normalize_obs(stacked), deterministic=True)
        actions = policy(obs)
        np.testing.assert_array_equal(_stack(actions, env.agents), expected)
        obs, *_ = env.step(actions)


def test_pretrained_mlp_model_loads_and_acts():
    assert (PRETRAINED_MLP_DIR / "model.zip").stat().st_size < 500_000
    cfg = json.loads((PRETRAINED_MLP_DIR / "config.json").read_text())
    env = barswarm_v0.parallel_env(config=make_config(**cfg["env"]))
    policy = load_policy(PRETRAINED_MLP_DIR, env=env)
    obs, _ = env.reset(seed=1000)
    for _ in range(20):
        actions = policy(obs)
        assert set(actions) == set(env.agents)
        stacked = _stack(actions, env.agents)
        assert stacked.shape == (10, 3) and np.isfinite(stacked).all() and np.abs(stacked).max() <= 1.0
        np.testing.assert_array_equal(stacked, _stack(policy(obs), env.agents))
        obs, *_ = env.step(actions)
    from baselines.policies import make_policy

    assert make_policy("pretrained_mlp", env).obs_size == env.unwrapped.obs_layout.size


def test_evaluate_includes_pretrained():
    proc = subprocess.run(
        [sys.executable, "-m", "baselines.evaluate", "--policies", "expert,pretrained", "--episodes", "1"]
        + ["--env", "max_cycles=100", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT,
    )
    assert proc.returncode == 0, proc.stderr
    header = proc.stdout.splitlines()[1]
    assert "expert" in header and "pretrained" in header


@pytest.mark.parametrize("n_workers", [0, 1])
def test_sigint_leaves_a_checkpoint_that_resume_continues(tmp_path, n_workers, interruptible):
    """Issue 7: an interrupted run (SIGINT) saves a checkpoint; --resume picks it up.

    With a worker, Ctrl-C is sent to the whole process group, as a terminal does.
    """
    import os
    import signal
    import time

    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "training.train", *SMOKE, "--total-timesteps", "10000000", "--no-progress-bar"]
    cmd += ["--n-workers", str(n_workers), "--out", str(run)]
    proc = interruptible(cmd)
    deadline = time.monotonic() + HANG_TIMEOUT
    while time.monotonic() < deadline and not list((run / "checkpoints").glob("model_*_steps.zip")):
        time.sleep(0.05)  # until the first periodic checkpoint is being written: Ctrl-C lands during the write
    if n_workers:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=HANG_TIMEOUT)
    assert proc.returncode == 130, err
    assert "interrupted at" in err and "--resume" in err and "Traceback" not in err
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["status"] == "interrupted"
    steps = max(int(p.name.split("_")[1]) for p in (run / "checkpoints").glob("model_*_steps.zip"))
    assert steps > 0
    # issue 12 item 17: the interrupted segment is recorded, with its time
    ((segment),) = cfg["segments"]
    assert segment["status"] == "interrupted" and segment["timesteps"] == steps and segment["seconds"] > 0
    assert cfg["wall_time_s"] == segment["seconds"] and cfg["timesteps"] == steps
    resumed = _train("--resume", "--out", str(run), "--total-timesteps", str(steps + 500), "--no-progress-bar")
    assert resumed.returncode == 0, resumed.stderr
    assert f"model_{steps}_steps.zip" in resumed.stdout
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["timesteps"] >= steps + 500 and cfg["status"] == "done"
    assert [s["resumed"] for s in cfg["segments"]] == [False, True]
    assert cfg["wall_time_s"] == pytest.approx(sum(s["seconds"] for s in cfg["segments"]), abs=0.15)


@pytest.mark.parametrize("stage", ["collect_sized_demonstrations", "warm_start_groups"])
def test_sigint_during_the_warm_start_keeps_a_run_that_resume_continues(stage, tmp_path, monkeypatch, capsys):
    """Issue 26 item 14: SIGINT (KeyboardInterrupt) while the expert demonstrates or while the policy is
    cloned exits 130 in one line, records ``interrupted`` and keeps the policy as a checkpoint."""
    import training.sb3.imitation as imitation
    from training.sb3.train import main

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(imitation, stage, interrupt)
    run = tmp_path / "run"
    assert main([*SMOKE, *SMOKE_BC, "--total-timesteps", "256", "--no-progress-bar", "--out", str(run)]) == 130
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "interrupted during the behaviour-cloning warm start" in err and "--resume" in err
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["status"] == "interrupted" and cfg["bc"]["interrupted"] is True and cfg["timesteps"] == 0
    assert cfg["segments"][0]["status"] == "interrupted" and cfg["training_seeds"]["rollouts"] == []
    assert (run / "checkpoints" / "model_0_steps.zip").is_file()
    load_policy(run / "checkpoints" / "model_0_steps.zip", env=barswarm_v0.parallel_env(n_bars=4))
    monkeypatch.undo()
    assert main(["--resume", "--out", str(run), "--total-timesteps", "256", "--no-progress-bar"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["timesteps"] >= 256 and [s["resumed"] for s in cfg["segments"]] == [
        False,
        True,
    ]


def test_sigint_of_a_sizes_run_does_not_offer_resume(tmp_path, monkeypatch, capsys):
    """Issue 26 item 15: --resume is refused with --sizes, so an interrupted --sizes run does not suggest it."""
    from stable_baselines3 import PPO

    from training.sb3.train import main

    def interrupt(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(PPO, "learn", interrupt)
    run = tmp_path / "run"
    argv = [*SMOKE, "--policy", "set", "--sizes", "3", "4", "--total-timesteps", "256", "--no-progress-bar"]
    assert main([*argv, "--out", str(run)]) == 130
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "interrupted at 0 timesteps" in err
    assert "continue with --resume" not in err and "--resume is not supported with --sizes" in err
    assert json.loads((run / "config.json").read_text())["status"] == "interrupted"
