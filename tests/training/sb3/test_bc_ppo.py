"""PPO with a behaviour-cloning term (``training.sb3.bc_ppo.BCPPO``, ``training.train --bc-weight``).

Oracles: SB3's own ``PPO`` (bit for bit at W_BC = 0; its logged loss on the same rollout at
W_BC > 0), and the BC term recomputed by hand with numpy from the policy's mean action and the
expert (``SwarmLawPolicy``) called on each observation row as one agent's observation.
"""

import json

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")
require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from baselines.swarm_law import SwarmLawPolicy  # noqa: E402
from tests.support.hang import run_module  # noqa: E402
from training.sb3.bc_ppo import BCPPO, ExpertLabeller  # noqa: E402
from training.sb3.vec_env import BarSwarmVecEnv  # noqa: E402

ENV = {"scenario": "paper_simulation", "n_bars": 4, "max_cycles": 16, "spawn_size": 2.0}
N_STEPS, COPIES = 16, 2
ROLLOUT = N_STEPS * COPIES * ENV["n_bars"]  # agent transitions per rollout
W_BC = 0.7


def build(cls, learning_rate=3e-4, n_epochs=2, batch_size=32, **kwargs):
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(0)
    venv = BarSwarmVecEnv(n_envs=COPIES, seed=3, **ENV)
    return cls(
        "MlpPolicy", venv, n_steps=N_STEPS, batch_size=batch_size, n_epochs=n_epochs, learning_rate=learning_rate,
        seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, **kwargs,
    )  # fmt: skip


def labeller():
    return ExpertLabeller(barswarm_v0.parallel_env(**ENV).unwrapped.config)


def test_zero_bc_weight_is_plain_ppo_bit_for_bit():
    import torch
    from stable_baselines3 import PPO

    models = []
    for cls, kwargs in ((PPO, {}), (BCPPO, {"bc_weight": 0.0})):  # each built then trained: one global RNG stream
        models.append(build(cls, **kwargs))
        if cls is PPO:
            start = {k: v.clone() for k, v in models[0].policy.state_dict().items()}
        models[-1].learn(total_timesteps=3 * ROLLOUT)
    plain, bc = (m.policy.state_dict() for m in models)
    assert all(torch.equal(plain[k], bc[k]) for k in plain)
    assert not all(torch.equal(start[k], plain[k]) for k in plain)  # it trained: the comparison compared updates
    assert "train/bc_loss" not in models[1].logger.name_to_value


def test_the_loss_is_ppos_plus_the_hand_computed_bc_term():
    """One rollout, one minibatch of all of it, learning rate 0 (the logged loss is at the rollout's weights)."""
    import torch
    from stable_baselines3 import PPO

    plain = build(PPO, learning_rate=0.0, n_epochs=1, batch_size=ROLLOUT)
    plain.learn(total_timesteps=ROLLOUT)
    bc = build(BCPPO, learning_rate=0.0, n_epochs=1, batch_size=ROLLOUT, bc_weight=W_BC, bc_labeller=labeller())
    bc.learn(total_timesteps=ROLLOUT)
    obs = bc.rollout_buffer.observations.reshape(ROLLOUT, -1)
    np.testing.assert_array_equal(obs, plain.rollout_buffer.observations.reshape(ROLLOUT, -1))  # the same rollout
    expert = SwarmLawPolicy(barswarm_v0.parallel_env(**ENV))
    labels = np.stack([expert({"bar_0": row})["bar_0"] for row in obs])
    with torch.no_grad():
        mean = bc.policy._predict(torch.as_tensor(obs), deterministic=True).numpy()
    mse = float(np.mean((mean - labels) ** 2))
    assert mse > 1e-4  # the untrained policy is far from the expert: the term is not vanishing
    logged, ppo_loss = bc.logger.name_to_value, plain.logger.name_to_value["train/loss"]
    assert logged["train/bc_loss"] == pytest.approx(mse, rel=1e-5)
    assert logged["train/loss"] == pytest.approx(ppo_loss + W_BC * mse, rel=1e-5, abs=1e-7)


def test_the_labeller_is_the_expert_on_each_row():
    env = barswarm_v0.parallel_env(**ENV)
    obs, _ = env.reset(seed=11)
    rows = np.stack([obs[a] for a in env.agents])
    expected = SwarmLawPolicy(env)(obs)
    np.testing.assert_array_equal(labeller()(rows), np.stack([expected[a] for a in env.agents]))
    with pytest.raises(ValueError, match=r"observations of shape \(4, 3\) are invalid"):
        labeller()(np.zeros((4, 3)))


def test_bad_bc_weights_are_refused():
    with pytest.raises(ValueError, match=r"bc_weight=-0.5 is invalid: must be >= 0"):
        build(BCPPO, bc_weight=-0.5)
    with pytest.raises(TypeError, match=r"bc_labeller=None is invalid: bc_weight > 0 needs a callable"):
        build(BCPPO, bc_weight=1.0)


# ----------------------------------------------------------- training.train --bc-weight
SMOKE = [
    *("--n-bars", "4", "--env", "max_cycles=16", "--env", "spawn_size=2.0", "--n-envs", "2", "--policy", "set"),
    *("--set-embed", "8", "--n-steps", "16", "--batch-size", "64", "--n-epochs", "1", "--net-arch", "8"),
    *("--checkpoint-freq", "100000", "--eval-freq", "0", "--eval-episodes", "1", "--no-progress-bar", "--seed", "0"),
]


def test_a_bc_run_logs_its_term_records_its_weight_and_loads(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from training import load_policy

    out = tmp_path / "run"
    proc = run_module("training.train", *SMOKE, "--bc-weight", "0.5", "--total-timesteps", "256", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "done" and cfg["args"]["bc_weight"] == 0.5
    (events,) = (out / "tb").rglob("events.out.tfevents.*")
    acc = EventAccumulator(str(events.parent))
    acc.Reload()
    assert [e.value > 0 for e in acc.Scalars("train/bc_loss")] == [True, True]  # two rollouts of 2 x 4 x 16
    env = barswarm_v0.parallel_env(n_bars=4, max_cycles=16, spawn_size=2.0)
    policy = load_policy(out, env=env)
    obs, _ = env.reset(seed=0)
    actions = policy(obs)
    assert set(actions) == set(obs) and all(np.isfinite(a).all() for a in actions.values())


@pytest.mark.parametrize(
    "args, message",
    [
        (["--bc-weight", "-1"], "--bc-weight=-1.0 is invalid: must be >= 0"),
        (["--bc-weight", "1", "--algo", "sac"], "--bc-weight=1.0 needs --algo ppo"),
        (["--bc-weight", "1"], "--bc-weight=1.0 needs the env's own observations: --policy set, or --no-normalize"),
        (["--bc-weight", "1", "--policy", "set", "--sizes", "3", "5"], "--bc-weight=1.0 is not supported with --sizes"),
    ],
)
def test_bc_weight_misuse_is_one_line(args, message, tmp_path, capsys):
    from training.sb3.train import main

    out = tmp_path / "empty"
    assert main([*args, "--out", str(out), "--no-progress-bar"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()
