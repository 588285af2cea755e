"""The names of the shipped policies (``training.pretrained_policy``): which folder each one loads.

``pretrained`` is the shipped set policy, the same files as ``pretrained_set`` (one policy replacing
both, as issue 22 allows), so it acts at any swarm size; ``pretrained_mlp`` is the fixed-size MLP
(10 bars). Each name is checked against ``load_policy`` of its folder on one observation, and the old
path constant is gone, so code written for the MLP's old name stops instead of loading the set policy.
"""

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")

import training  # noqa: E402
from barswarm_env import barswarm_v0  # noqa: E402
from barswarm_env.sizing import sized_kwargs  # noqa: E402
from baselines.policies import make_policy  # noqa: E402
from training import PRETRAINED_MLP_DIR, PRETRAINED_SET_DIR, load_policy  # noqa: E402
from training.core.layout import LayoutMismatchError  # noqa: E402

SEED = 1000


def _actions(policy, env, obs):
    actions = policy(obs)
    return np.stack([actions[a] for a in env.possible_agents])


def _env_and_obs(n_bars):
    env = barswarm_v0.parallel_env(**sized_kwargs(n_bars))
    obs, _ = env.reset(seed=SEED)
    return env, obs


@pytest.mark.parametrize("n_bars", [10, 30])
def test_pretrained_is_the_shipped_set_policy_at_any_size(n_bars):
    env, obs = _env_and_obs(n_bars)
    expected = _actions(load_policy(PRETRAINED_SET_DIR, env=env), env, obs)
    assert expected.shape == (n_bars, 3) and np.abs(expected).max() > 0
    for name in ("pretrained", "pretrained_set"):
        np.testing.assert_array_equal(_actions(make_policy(name, env), env, obs), expected, err_msg=name)


def test_pretrained_mlp_is_the_shipped_mlp_and_not_the_set_policy():
    env, obs = _env_and_obs(10)
    expected = _actions(load_policy(PRETRAINED_MLP_DIR, env=env), env, obs)
    mlp = _actions(make_policy("pretrained_mlp", env), env, obs)
    np.testing.assert_array_equal(mlp, expected)
    assert np.abs(mlp - _actions(make_policy("pretrained", env), env, obs)).max() > 1e-3


def test_pretrained_mlp_keeps_its_ten_bars():
    env, _ = _env_and_obs(30)
    with pytest.raises(LayoutMismatchError, match="expects observations of size 67"):
        make_policy("pretrained_mlp", env)


def test_the_mlps_old_folder_and_constant_are_gone():
    assert PRETRAINED_MLP_DIR.name == "pretrained_mlp" and PRETRAINED_SET_DIR.name == "pretrained_set"
    assert not (PRETRAINED_MLP_DIR.parent / "pretrained").exists()
    assert not hasattr(training, "PRETRAINED_DIR") and not hasattr(training.pretrained_policy, "PRETRAINED_DIR")
