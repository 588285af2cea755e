"""Orchard configs that could not reset, spawn or succeed are refused when the config is built, naming the field."""

import numpy as np
import pytest

from barswarm_env import barswarm_v0, make_config
from barswarm_env.scenarios.orchard.scenario import MAX_TRUNKS


def test_aggregation_with_one_tree_per_row_is_refused_and_two_trees_reset():
    with pytest.raises(ValueError, match=r"trees_per_row=1 is invalid with scenario='orchard_aggregate'"):
        make_config(scenario="orchard_aggregate", trees_per_row=1)
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", trees_per_row=2)
    env.reset(seed=0)  # the corridors have a length: the spawn draws in them
    env.close()


@pytest.mark.parametrize("headland", [0.001, 0.5, 0.7, 0.715])
def test_transit_headland_shorter_than_a_bar_plus_jitter_is_refused(headland):
    with pytest.raises(ValueError, match=rf"headland={headland!r} is invalid with scenario='orchard_transit'"):
        make_config(scenario="orchard_transit", headland=headland)


def test_the_shortest_accepted_transit_headland_resets():
    need = 2 * 0.3325 + 0.05  # 2 max(half_length) + trunk_jitter
    env = barswarm_v0.parallel_env(scenario="orchard_transit", headland=need + 0.05, n_bars=2)
    env.reset(seed=0)
    env.close()


def test_an_orchard_beyond_max_position_is_refused_and_one_inside_accepts_its_own_poses():
    with pytest.raises(ValueError, match=r"reaches 1\.5e\+06 m from the origin.*max_position"):
        make_config(scenario="orchard_aggregate", row_spacing=1e6)
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", row_spacing=100.0)
    env.reset(seed=0)
    poses = env.unwrapped.poses.copy()
    assert np.abs(poses[:, :2]).max() <= env.unwrapped.config.max_position
    env.reset(seed=1, options={"poses": poses})  # the env's own spawn is a valid start
    env.close()


@pytest.mark.parametrize("scenario", ["orchard_aggregate", "orchard_transit"])
def test_spawn_connected_and_spawn_size_are_refused_on_orchards(scenario):
    with pytest.raises(ValueError, match=r"spawn_connected=True is invalid with scenario"):
        make_config(scenario=scenario, spawn_connected=True, topology="proximity")
    with pytest.raises(ValueError, match=r"spawn_size=12\.0 is invalid with scenario"):
        make_config(scenario=scenario, spawn_size=12.0)
    make_config(scenario=scenario, spawn_size=6.0)  # the default (as a saved config.json holds it) is accepted


def test_goal_radius_below_a_half_length_is_refused_and_a_half_length_accepted():
    with pytest.raises(ValueError, match=r"goal_radius=0\.3 is invalid: must be >= the longest half_length"):
        make_config(scenario="orchard_transit", goal_radius=0.3)
    make_config(scenario="orchard_transit", goal_radius=0.3325)
    make_config(scenario="orchard_aggregate", goal_radius=0.3)  # aggregation has no goal


def test_more_trunks_than_max_trunks_are_refused():
    rows = 4
    with pytest.raises(ValueError, match=rf"= {rows * (MAX_TRUNKS // rows + 1)} trunks is invalid"):
        make_config(scenario="orchard_aggregate", orchard_rows=rows, trees_per_row=MAX_TRUNKS // rows + 1)
    make_config(scenario="orchard_aggregate", orchard_rows=rows, trees_per_row=MAX_TRUNKS // rows)
