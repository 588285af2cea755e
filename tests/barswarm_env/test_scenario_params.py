"""A scenario's own parameters: declared by the scenario, given as keywords, checked, saved flat, loaded back.

``tests/support/beacon_scenario/`` is a whole test-only scenario with its own parameter dataclass and its
own expert: the folder plus one registry line each (the scenario's, the expert's). The orchard's
parameters (``OrchardParams``) take the same path; runs saved when every orchard parameter was a
config field (flat in config.json whatever the scenario) still load.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from barswarm_env import barswarm_v0, make_config, scenarios
from barswarm_env.scenarios.orchard.params import OrchardParams
from baselines import experts
from baselines.policies import make_policy
from tests.support.beacon_scenario.expert import BeaconExpert
from tests.support.beacon_scenario.params import BeaconParams


@pytest.fixture
def beacon():
    scenarios.register("beacon", "tests.support.beacon_scenario.scenario")  # the scenario's registry line
    experts.register_expert("beacon", "tests.support.beacon_scenario.expert:BeaconExpert")  # its expert's
    yield "beacon"
    scenarios.unregister("beacon")
    experts.unregister_expert("beacon")


def test_the_scenarios_keywords_reach_its_parameters_and_its_metric(beacon):
    env = barswarm_v0.parallel_env(scenario=beacon, n_bars=3, beacon_x=2.0, arrival_radius=0.25)
    cfg = env.unwrapped.config
    assert cfg.scenario_params == BeaconParams(beacon_x=2.0, arrival_radius=0.25)
    assert (cfg.beacon_x, cfg.beacon_y, cfg.arrival_radius) == (2.0, 0.0, 0.25)
    assert cfg.given_fields == {"scenario", "n_bars", "beacon_x", "arrival_radius"}
    env.reset(seed=0)
    centroid = env.unwrapped.poses[:, :2].mean(axis=0)  # the oracle: the beacon's distance by hand
    expected = float(np.hypot(centroid[0] - 2.0, centroid[1]))
    assert env.unwrapped.swarm_metrics()["beacon_distance"] == pytest.approx(expected, abs=1e-12)


def test_its_expert_is_found_by_the_expert_lookup(beacon):
    env = barswarm_v0.parallel_env(scenario=beacon, n_bars=3)
    assert type(make_policy("expert", env)) is BeaconExpert
    plain = barswarm_v0.parallel_env(n_bars=3)
    assert type(make_policy("expert", plain)).__name__ == "SwarmLawPolicy"


@pytest.mark.parametrize(
    "kwargs, error, text",
    [
        ({"beacon_x": "far"}, TypeError, r"beacon_x='far' is invalid: must be a real number"),
        ({"beacon_x": 1e3}, ValueError, r"beacon_x=1000.0 is invalid: must be >= -100.0 and <= 100.0"),
        ({"arrival_radius": 0.0}, ValueError, r"arrival_radius=0.0 is invalid: must be > 0.0"),
        ({"arrival_radius": 0.01}, ValueError, r"arrival_radius=0.01 is invalid with bar_radius=0.02"),
        ({"beacon_xx": 1.0}, TypeError, r"unknown config field 'beacon_xx'; did you mean 'beacon_x'\?"),
    ],
)
def test_its_parameters_are_checked_naming_field_value_and_what_is_allowed(beacon, kwargs, error, text):
    with pytest.raises(error, match=text):
        barswarm_v0.parallel_env(scenario=beacon, **kwargs)


def test_another_scenarios_parameter_is_refused_off_its_default(beacon):
    with pytest.raises(ValueError, match=r"beacon_x=2.0 is invalid with scenario='random': .*\('beacon',\)"):
        make_config(beacon_x=2.0)
    assert make_config(beacon_x=1.0) == make_config()  # at its default: what a saved run may hold


def test_saved_flat_and_loaded_back(beacon):
    cfg = make_config(scenario=beacon, beacon_y=-3.0)
    saved = cfg.to_dict()
    assert saved["beacon_y"] == -3.0 and "scenario_params" not in saved
    assert make_config(**saved) == cfg
    assert cfg.replace(n_bars=4).beacon_y == -3.0


def test_runs_saved_with_every_orchard_field_flat_still_load():
    """Before OrchardParams, config.json held the 15 orchard fields flat, whatever the scenario."""
    orchard_defaults = {f.name: f.default for f in dataclasses.fields(OrchardParams)}
    old_random = {**make_config().to_dict(), **orchard_defaults}
    assert make_config(**old_random) == make_config()
    assert "trunk_radius" not in make_config(**old_random).given_fields  # not a parameter this config holds
    assert barswarm_v0.parallel_env(config=make_config(**old_random)).unwrapped.config == make_config()
    old_orchard = {**make_config(scenario="orchard_transit").to_dict(), **orchard_defaults, "trunk_radius": 0.15}
    loaded = make_config(**old_orchard)
    assert loaded.scenario_params == OrchardParams(trunk_radius=0.15) and loaded.trunk_radius == 0.15
    assert loaded.to_dict() == old_orchard  # written the same way: flat


def test_a_bare_config_takes_no_scenario_parameter():
    from barswarm_env import BarSwarmConfig

    with pytest.raises(TypeError, match="unknown config field 'trunk_radius'"):
        BarSwarmConfig(scenario="orchard", trunk_radius=0.1)
    bare = BarSwarmConfig(scenario="orchard", n_bars=4)
    built = barswarm_v0.parallel_env(config=bare).unwrapped.config
    assert built.scenario_params == OrchardParams() and built.n_bars == 4
    assert built.max_cycles == 1000  # the orchard's preset fills what the bare config was not given


def test_a_parameter_read_twice_is_the_same_and_the_config_still_compares_copies_and_pickles():
    """The config keeps a parameter read through its attribute fallback: nothing else about it may change."""
    import copy
    import pickle

    cfg, fresh = make_config(scenario="orchard_aggregate"), make_config(scenario="orchard_aggregate")
    first = cfg.trunk_radius
    assert cfg.trunk_radius == first == cfg.scenario_params.trunk_radius  # the kept value is the parameter's
    assert cfg == fresh and hash(cfg) == hash(fresh) and repr(cfg) == repr(fresh)
    for other in (copy.deepcopy(cfg), pickle.loads(pickle.dumps(cfg))):
        assert other == fresh and other.trunk_radius == first
    changed = dataclasses.replace(cfg, scenario_params=dataclasses.replace(cfg.scenario_params, trunk_radius=0.2))
    assert changed.trunk_radius == 0.2  # a new config reads its own parameters, not the kept one
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.trunk_radius = 0.3
