"""The TorchRL route: training.benchmarl.torchrl_env.make_torchrl_env (PettingZooWrapper, group "bar", state, metrics).

Skipped only when torchrl (the ``benchmarl`` extra) is not installed. Oracles: TorchRL's
own ``check_env_specs``, and the barswarm PettingZoo env itself stepped with the same
seed and actions (observations, state, metrics must match it).
"""

import numpy as np
import pytest

from tests.support.optional import require

torchrl = require("torchrl")

import torch  # noqa: E402
from torchrl.envs.utils import check_env_specs, step_mdp  # noqa: E402

from barswarm_env import barswarm_v0  # noqa: E402
from training.benchmarl.torchrl_env import GROUP, METRICS_KEY, SWARM_KEYS, make_torchrl_env  # noqa: E402

torch.set_num_threads(1)

ROUTES = {
    "bar": {},
    "unicycle": {"embodiment": "unicycle"},
    "proximity": {"topology": "proximity"},
    "unicycle_proximity": {"embodiment": "unicycle", "topology": "proximity"},
}


@pytest.mark.parametrize("kwargs", list(ROUTES.values()), ids=list(ROUTES))
def test_check_env_specs_parallel(kwargs):
    env = make_torchrl_env(seed=0, **kwargs)
    check_env_specs(env, seed=None)
    base = barswarm_v0.parallel_env(**kwargs)
    n, size = base.config.n_bars, base.obs_layout.size
    spec = env.full_observation_spec
    assert spec[GROUP, "observation"].shape == (n, size)
    assert spec["state"].shape == base.state_space.shape
    assert env.full_action_spec[GROUP, "action"].shape == (n, base.action_space("bar_0").shape[0])
    for key in SWARM_KEYS:
        assert (METRICS_KEY, key) in spec.keys(True)


@pytest.mark.parametrize("kwargs", [{}, {"embodiment": "unicycle"}], ids=["bar", "unicycle"])
def test_check_env_specs_aec_with_mask(kwargs):
    env = make_torchrl_env(aec=True, seed=0, scenario="paper_experiment", **kwargs)
    check_env_specs(env, seed=None)
    assert env.full_observation_spec[GROUP, "mask"].shape == (3,)
    td = env.rollout(7)
    mask = td[GROUP, "mask"]
    assert (mask.sum(-1) == 1).all()  # one bar acts per TorchRL step, in turn
    assert mask.float().argmax(-1).tolist() == [0, 1, 2, 0, 1, 2, 0]


def test_info_spec_has_new_contacts():
    """Reset infos carry the step keys, so the wrapper's info spec (built from reset) keeps new_contacts."""
    env = make_torchrl_env(seed=0, scenario="paper_experiment")
    assert (GROUP, "info", "new_contacts") in env.full_observation_spec.keys(True)
    td = env.rollout(3)
    assert td["next", GROUP, "info", "new_contacts"].shape == (3, 3)


def _fixed_actions(n_steps, n_bars, size, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n_steps, n_bars, size)).astype(np.float32)


@pytest.mark.parametrize("kwargs", [{}, {"embodiment": "unicycle", "topology": "proximity"}], ids=["bar", "unicycle"])
def test_parallel_route_matches_the_pettingzoo_env(kwargs):
    """Observations, state and every swarm metric equal the env's own, step by step (same seed, same actions)."""
    seed, steps = 11, 12
    env = make_torchrl_env(seed=seed, **kwargs)
    ref = barswarm_v0.parallel_env(**kwargs)
    ref.reset(seed=seed)  # the wrapper resets once with its seed when it is built ...
    obs, _ = ref.reset()  # ... so its first episode is the next one of that seed's stream
    n, size = ref.config.n_bars, ref.action_space("bar_0").shape[0]
    actions = _fixed_actions(steps, n, size)
    td = env.reset()
    j0 = ref.swarm_metrics()["lyapunov"]
    np.testing.assert_allclose(td[GROUP, "observation"].numpy(), np.stack([obs[a] for a in ref.agents]), rtol=1e-6)
    for t in range(steps):
        td[GROUP, "action"] = torch.as_tensor(actions[t])
        td = env.step(td)
        nxt = td["next"]
        obs, rewards, *_ = ref.step(dict(zip(ref.agents, actions[t])))
        np.testing.assert_allclose(nxt[GROUP, "observation"].numpy(), np.stack(list(obs.values())), rtol=1e-5)
        np.testing.assert_allclose(nxt[GROUP, "reward"].numpy().ravel(), list(rewards.values()), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(nxt["state"].numpy(), ref.state(), rtol=1e-5, atol=1e-6)
        metrics = ref.swarm_metrics()
        expected = {k: metrics[k] for k in SWARM_KEYS if k != "j_reduction"}
        expected["j_reduction"] = 1.0 - metrics["lyapunov"] / j0
        for key, value in expected.items():
            np.testing.assert_allclose(nxt[METRICS_KEY, key].item(), value, rtol=1e-5, atol=1e-6, err_msg=key)
        td = step_mdp(td)


def test_aec_route_matches_the_parallel_env():
    """N AEC turns are one parallel step: the state after 2 cycles equals the parallel env's."""
    seed = 4
    env = make_torchrl_env(aec=True, seed=seed, scenario="paper_experiment")
    ref = barswarm_v0.parallel_env(scenario="paper_experiment")
    ref.reset(seed=seed)
    ref.reset()  # as the wrapper: one reset with the seed at construction, then the episode's
    actions = _fixed_actions(2, 3, 3, seed=1)
    td = env.reset()
    for cycle in range(2):
        for k in range(3):
            act = torch.zeros(3, 3)
            act[k] = torch.as_tensor(actions[cycle, k])
            td[GROUP, "action"] = act
            td = step_mdp(env.step(td))
        ref.step(dict(zip(ref.agents, actions[cycle])))
    np.testing.assert_allclose(td["state"].numpy(), ref.state(), rtol=1e-5, atol=1e-6)


def test_metrics_restart_at_reset():
    env = make_torchrl_env(seed=2, scenario="paper_experiment", max_cycles=5)
    td = env.rollout(12, break_when_any_done=False)  # two episodes and a bit: auto-reset after step 5
    j_red = td["next", METRICS_KEY, "j_reduction"].ravel()
    done = td["next", "done"].ravel()
    assert done.nonzero().ravel().tolist() == [4, 9]
    # the step after a reset is measured against the new episode's J(0), not the old one's
    reset_td = td[5]
    assert reset_td[METRICS_KEY, "j_reduction"].item() == pytest.approx(0.0, abs=1e-6)
    assert torch.isfinite(j_red).all()


def test_without_swarm_metrics_is_the_bare_wrapper():
    env = make_torchrl_env(seed=0, scenario="paper_experiment", swarm_metrics=False)
    assert isinstance(env, torchrl.envs.PettingZooWrapper)
    assert METRICS_KEY not in env.full_observation_spec.keys()


def test_bad_arguments_are_clear_errors():
    with pytest.raises(TypeError, match="n_barz"):
        make_torchrl_env(n_barz=3)
    with pytest.raises(TypeError, match="aec"):
        make_torchrl_env(aec="yes")


def test_failed_bars_are_masked_and_the_episode_goes_on():
    """Failures on: a failed bar is done and masked from its step on, and the episode runs to max_cycles."""
    env = make_torchrl_env(seed=0, n_bars=4, failure_step=3, failure_count=2, max_cycles=10)
    check_env_specs(env, seed=None)
    td = env.rollout(10, break_when_any_done=False)
    done = td["next", "done"].squeeze(-1)
    assert not done[:9].any() and done[9]  # no reset at the failure: only the time limit ends it
    mask = td["next", GROUP, "mask"]
    assert mask[:2].all()
    dead = ~mask[2]
    assert int(dead.sum()) == 2 and (mask[2:9] == mask[2]).all()  # at the time limit every bar is done
    assert td["next", GROUP, "terminated"][2].squeeze(-1)[dead].all()
    assert (td["next", GROUP, "reward"][3:].squeeze(-1)[:, dead] == 0).all()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"topology": "proximity", "interaction_radius": 0.1},
        {"topology": "proximity", "n_bars": 2, "interaction_radius": 0.3},
    ],
    ids=["no_edge", "two_bars"],
)
def test_a_reset_without_any_edge_gives_nan_j_reduction_not_a_crash(kwargs):
    """J_0 = 0 when the proximity graph has no edge at reset: j_reduction is nan, as in the evaluation's summaries."""
    base = barswarm_v0.parallel_env(**kwargs)
    base.reset(seed=0)
    assert base.unwrapped.swarm_metrics()["lyapunov"] == 0.0  # the case under test: no edge at reset
    env = make_torchrl_env(seed=0, **kwargs)
    check_env_specs(env, seed=None)
    td = env.reset()
    assert torch.isnan(td[METRICS_KEY, "j_reduction"]).all()
    assert torch.isfinite(td[METRICS_KEY, "lyapunov"]).all()
