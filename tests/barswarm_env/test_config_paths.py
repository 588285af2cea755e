"""One construction path for configs (issue-12 item 3) and refusal of values that break the numbers (item 7)."""

import dataclasses
import pickle
import warnings

import numpy as np
import pytest

from barswarm_env import BarSwarmConfig, barswarm_v0, make_config
from barswarm_env.construction import EMBODIMENT_PRESETS, SCENARIO_PRESETS


@pytest.mark.parametrize("scenario", sorted(SCENARIO_PRESETS))
@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_every_entry_point_applies_the_preset(scenario, embodiment):
    preset = {**SCENARIO_PRESETS[scenario], **EMBODIMENT_PRESETS.get((scenario, embodiment), {})}
    direct = make_config(scenario=scenario, embodiment=embodiment)
    via_env = barswarm_v0.parallel_env(config=BarSwarmConfig(), scenario=scenario, embodiment=embodiment).config
    via_replace = make_config().replace(scenario=scenario, embodiment=embodiment)
    for cfg in (direct, via_env, via_replace):
        assert cfg == direct
        for name, value in preset.items():
            assert getattr(cfg, name) == value, (name, getattr(cfg, name), value)


def test_given_fields_win_over_presets_and_survive_replace():
    cfg = BarSwarmConfig(n_bars=7)
    moved = barswarm_v0.parallel_env(config=cfg, scenario="paper_experiment").config
    assert moved.n_bars == 7  # the caller's value
    assert moved.spawn_size == SCENARIO_PRESETS["paper_experiment"]["spawn_size"]  # the preset's
    back = moved.replace(scenario="random")
    assert back.spawn_size == BarSwarmConfig().spawn_size and back.n_bars == 7
    assert moved.given_fields == {"n_bars", "scenario"}


def test_unknown_field_through_config_gets_the_hint():
    with pytest.raises(TypeError, match="did you mean 'n_bars'"):
        barswarm_v0.parallel_env(config=BarSwarmConfig(), n_barz=3)
    with pytest.raises(TypeError, match="did you mean 'n_bars'"):
        BarSwarmConfig(n_barz=3)


def test_saved_configs_round_trip():
    cfg = make_config(scenario="paper_simulation", embodiment="unicycle", n_bars=12)
    assert make_config(**cfg.to_dict()) == cfg
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert pickle.loads(pickle.dumps(cfg)).given_fields == cfg.given_fields
    assert dataclasses.replace(cfg) == cfg


@pytest.mark.parametrize(
    "kwargs, error, text",
    [
        ({"attraction": 10**400}, ValueError, "attraction=.* must be finite"),
        ({"half_length": 10**400}, ValueError, "half_length=.* must be finite"),
        ({"substeps": 2**63}, ValueError, "substeps=.* must be .*<= 1000"),
        ({"scenario": []}, TypeError, "scenario=\\[\\] is invalid: must be a str"),
        ({"embodiment": {}}, TypeError, "embodiment=\\{\\} is invalid: must be a str"),
        ({"attraction": 1e308}, ValueError, "attraction=1e\\+308 is invalid: must be .*<= 1000000.0"),
        ({"spawn_size": 1e200}, ValueError, "spawn_size=1e\\+200 is invalid: spawned coordinates must stay"),
        ({"robot_radius": 1.0}, ValueError, "robot_radius=1.0 is invalid"),
    ],
)
def test_values_that_break_the_numbers_are_refused(kwargs, error, text):
    with pytest.raises(error, match=text):
        BarSwarmConfig(**kwargs)
FLOAT_FIELDS = [
    f.name for f in dataclasses.fields(BarSwarmConfig) if not f.metadata.get("int") and "choices" not in f.metadata
]
EXTREMES = (1e308, 1e200, 1e6, 1e-6, 1e-200, 1e-310)


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
@pytest.mark.parametrize("name", FLOAT_FIELDS)
def test_accepted_extremes_keep_the_state_finite(name, embodiment):
    """Every value the config accepts gives finite observations, rewards and metrics (or is refused)."""
    for value in EXTREMES:
        try:
            env = barswarm_v0.parallel_env(n_bars=3, embodiment=embodiment, **{name: value})
            env.reset(seed=0)
        except (ValueError, TypeError):
            continue
        rng = np.random.default_rng(0)
        shape = env.action_space("bar_0").shape
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(20):
                obs, rewards, *_ = env.step({a: rng.uniform(-1, 1, shape) for a in env.agents})
                m = env.unwrapped.swarm_metrics()
                values = [*np.concatenate(list(obs.values())), *rewards.values(), m["lyapunov"], m["diameter"]]
                assert np.all(np.isfinite(values)), (name, value)
