"""One construction path for configs (issue-12 item 3) and refusal of values that break the numbers (item 7)."""

import dataclasses
import pickle

import pytest

from barswarm_env import BarSwarmConfig, barswarm_v0, make_config
from barswarm_env.config import EMBODIMENT_PRESETS, SCENARIO_PRESETS


@pytest.mark.parametrize("scenario", sorted(SCENARIO_PRESETS))
@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_every_entry_point_applies_the_preset(scenario, embodiment):
    preset = {**SCENARIO_PRESETS[scenario], **EMBODIMENT_PRESETS.get((scenario, embodiment), {})}
    direct = BarSwarmConfig(scenario=scenario, embodiment=embodiment)
    via_env = barswarm_v0.parallel_env(config=BarSwarmConfig(), scenario=scenario, embodiment=embodiment).config
    via_replace = BarSwarmConfig().replace(scenario=scenario, embodiment=embodiment)
    for cfg in (direct, via_env, via_replace, make_config(scenario=scenario, embodiment=embodiment)):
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
        ({"substeps": 2**63}, ValueError, "substeps=.* must be <="),
        ({"scenario": []}, TypeError, "scenario=\\[\\] is invalid: must be a str"),
        ({"embodiment": {}}, TypeError, "embodiment=\\{\\} is invalid: must be a str"),
        ({"attraction": 1e308}, ValueError, "attraction=1e\\+308 is invalid: must be <="),
        ({"spawn_size": 1e200}, ValueError, "spawn_size=1e\\+200 is invalid: must be <="),
        ({"robot_radius": 1.0}, ValueError, "robot_radius=1.0 is invalid"),
    ],
)
def test_values_that_break_the_numbers_are_refused(kwargs, error, text):
    with pytest.raises(error, match=text):
        BarSwarmConfig(**kwargs)
