"""The scenario plug-in: registry, a test-only walled-square scenario, static contacts, unchanged plain scenarios."""

from __future__ import annotations

import ast
import pathlib
import pickle
import subprocess
import sys
import types

import numpy as np
import pytest
import shapely

import barswarm_env
from barswarm_env import barswarm_v0, make_config
from barswarm_env.construction import EMBODIMENT_PRESETS, SCENARIO_PRESETS
from barswarm_env.render import STATIC_BODY_COLOUR
from barswarm_env.scenarios import Scenario, StaticBodies, register, scenario_names, unregister
from barswarm_env.snapshot import backend_name
from tests.support.optional import require
from tests.support.pettingzoo_suites import run_pettingzoo_suites
from tests.support.scenario_trajectory import EMBODIMENTS, SCENARIOS, fixture_path, trajectory
from tests.support.shapely_oracle import bar_segment
from tests.support.walled_square import WALL_RADIUS, WalledSquare

NAME = "walled_square"


@pytest.fixture
def walled():
    """Register the test scenario for one test (one registry line), and remove it afterwards."""
    register(NAME, WalledSquare)
    yield NAME
    unregister(NAME)


def walls_of(env) -> list[shapely.LineString]:
    st = env.unwrapped.scenario.statics
    return [shapely.LineString([a, b]) for a, b in zip(st.a, st.b)]


# ------------------------------------------------------------------ registry and config
def test_config_lists_registered_scenarios_and_refuses_others(walled):
    assert scenario_names()[:3] == ("random", "paper_simulation", "paper_experiment")
    cfg = make_config(scenario=walled)
    assert (cfg.n_bars, cfg.spawn_size) == (4, 2.0)  # the scenario's preset
    assert make_config(scenario=walled, n_bars=6).n_bars == 6  # the caller's keyword wins
    assert SCENARIO_PRESETS[walled] == {"n_bars": 4, "spawn_size": 2.0}
    unregister(walled)
    with pytest.raises(ValueError, match="scenario='walled_square' is invalid: must be one of"):
        make_config(scenario=walled)
    register(walled, WalledSquare)  # for the fixture's teardown


def test_a_scenario_registers_by_module_path():
    """The registry line of a built-in is a module path: the module is imported on first use."""
    register("walled_by_path", "tests.support.walled_square")
    register("walled_by_class_path", "tests.support.walled_square:WalledSquare")
    try:
        assert make_config(scenario="walled_by_path").n_bars == WalledSquare.preset["n_bars"]
        env = barswarm_v0.parallel_env(scenario="walled_by_path")
        env.reset(seed=0)
        assert isinstance(env.unwrapped.scenario, WalledSquare) and len(env.unwrapped.scenario.statics) == 4
        assert make_config(scenario="walled_by_class_path").spawn_size == WalledSquare.preset["spawn_size"]
    finally:
        unregister("walled_by_path")
        unregister("walled_by_class_path")


def test_presets_views_match_the_scenario_modules():
    assert dict(SCENARIO_PRESETS) == {
        "random": {},
        "paper_simulation": {"n_bars": 10, "spawn_size": 6.0},
        "paper_experiment": {"n_bars": 3, "spawn_size": 3.0},
        "orchard": {"n_bars": 10, "max_cycles": 1000},
        "orchard_aggregate": {"n_bars": 10, "max_cycles": 1000},
        "orchard_transit": {"n_bars": 10, "max_cycles": 1500},
    }
    assert dict(EMBODIMENT_PRESETS) == {
        ("paper_simulation", "unicycle"): {"repulsion": 0.1},
        **{(name, "unicycle"): {"repulsion": 0.1} for name in ("orchard", "orchard_aggregate", "orchard_transit")},
    }


def test_register_refuses_bad_names_and_built_ins():
    with pytest.raises(ValueError, match="already registered"):
        register("random", WalledSquare)
    with pytest.raises(ValueError, match="built in"):
        unregister("random")
    with pytest.raises(ValueError, match="identifier"):
        register("walled square", WalledSquare)
    with pytest.raises(TypeError, match="Scenario subclass"):
        register("other", 3)


def test_config_lists_names_without_importing_scenario_modules():
    """The registry imports nothing of barswarm; listing names loads no scenario module."""
    registry = pathlib.Path(barswarm_env.__file__).parent / "scenarios" / "registry.py"
    imported = {
        alias.name.split(".")[0]
        for node in ast.walk(ast.parse(registry.read_text()))
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in (node.names if isinstance(node, ast.Import) else [types.SimpleNamespace(name=node.module or ".")])
    }
    assert imported <= {"__future__", "importlib", "typing"}, imported
    code = (
        "import sys; import barswarm_env.construction as c; names = tuple(c.SCENARIOS); "
        "print(names, sorted(m for m in sys.modules if m.startswith("
        "('barswarm_env.scenarios.random', 'barswarm_env.scenarios.paper_', 'barswarm_env.scenarios.orchard'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    names = "'random', 'paper_simulation', 'paper_experiment', 'orchard', 'orchard_aggregate', 'orchard_transit'"
    assert out.strip() == f"({names}) []"


# ------------------------------------------------------------------ plain scenarios unchanged
@pytest.mark.parametrize("embodiment", EMBODIMENTS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_plain_scenarios_replay_the_recorded_trajectories(scenario, embodiment):
    """Observations, rewards and poses bit for bit as recorded before the plug-in (support/scenario_trajectory.py)."""
    recorded = np.load(fixture_path(backend_name()))
    now = trajectory(scenario, embodiment)
    for name, value in now.items():
        ref = recorded[f"{scenario}-{embodiment}-{name}"]
        assert value.shape == ref.shape and value.dtype == ref.dtype
        np.testing.assert_array_equal(value, ref, err_msg=f"{scenario}/{embodiment}: {name} changed")


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_plain_scenarios_have_no_static_bodies_and_report_zero(scenario):
    env = barswarm_v0.parallel_env(scenario=scenario)
    obs, infos = env.reset(seed=0)
    uw = env.unwrapped
    assert len(uw.scenario.statics) == 0 and uw.scenario_slices == {}
    assert env.observation_space("bar_0").shape == (uw.obs_layout.size,)
    assert all(info == {"new_contacts": 0, "new_static_contacts": 0} for info in infos.values())
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert all(info["new_static_contacts"] == 0 for info in infos.values())
    assert uw.swarm_metrics()["static_collisions"] == 0


# ------------------------------------------------------------------ walled square
def drive_into_wall(walled, steps=40, **kwargs):
    """Two bars parallel to x near the right wall, far apart in y, driven forward (towards the wall)."""
    env = barswarm_v0.parallel_env(scenario=walled, n_bars=2, **kwargs)
    c = env.unwrapped.scenario.wall_axis()
    x = c - WALL_RADIUS - 0.5  # bar end B 0.5 - h = 0.17 m from the wall's face
    env.reset(seed=0, options={"poses": [[x, -0.8, 0.0], [x, 0.8, 0.0]]})
    out = []
    for _ in range(steps):
        step = env.step({a: np.array([1.0, 0.0, 0.0], dtype=np.float32) for a in env.agents})
        out.append(step)
    return env, out


def test_bars_hitting_walls_are_static_contacts_not_agent_contacts(walled):
    env, steps = drive_into_wall(walled)
    metrics = env.unwrapped.swarm_metrics()
    per_step = np.array([[s[4][a]["new_static_contacts"] for a in ("bar_0", "bar_1")] for s in steps])
    agent = np.array([[s[4][a]["new_contacts"] for a in ("bar_0", "bar_1")] for s in steps])
    assert per_step.sum(axis=0).tolist() == [1, 1]  # each bar met the wall once, and stayed on it
    assert agent.sum() == 0 and metrics["collisions"] == 0
    assert metrics["static_collisions"] == 2
    assert env.unwrapped.touching_static.all() and not env.unwrapped.touching.any()
    # oracle: each bar's capsule is at the wall's surface (shapely distance of the centrelines)
    right = walls_of(env)[1]
    for pose in env.unwrapped.poses:
        gap = bar_segment(pose, env.unwrapped.config.half_length).distance(right) - WALL_RADIUS - 0.02
        assert abs(gap) < 0.01
    # the scenario's metric and observation agree with shapely too
    assert metrics["min_wall_clearance"] == pytest.approx(
        min(
            min(bar_segment(p, 0.3325).distance(w) for w in walls_of(env)) - WALL_RADIUS - 0.02
            for p in env.unwrapped.poses
        ),
        abs=1e-6,
    )


def test_static_contacts_are_penalised_by_collision_penalty(walled):
    _, free = drive_into_wall(walled, collision_penalty=0.0)
    _, paid = drive_into_wall(walled, collision_penalty=2.5)
    for (_, r0, *_, info), (_, r1, *_) in zip(free, paid):
        for a in r0:
            assert r0[a] - r1[a] == pytest.approx(2.5 * info[a]["new_static_contacts"], abs=1e-12)


def test_robots_hitting_walls_are_static_contacts(walled):
    """Unicycles: vertical bars near the right wall, robots backing towards it; the robots meet the wall first."""
    env = barswarm_v0.parallel_env(scenario=walled, n_bars=2, embodiment="unicycle")
    c = env.unwrapped.scenario.wall_axis()
    x = c - WALL_RADIUS - 0.2
    env.reset(seed=0, options={"poses": [[x, -0.6, np.pi / 2], [x, 0.6, np.pi / 2]]})
    backwards = np.array([-1.0, 0.0, -1.0, 0.0], dtype=np.float32)  # robots face -x (across the bar): back up
    first = None
    for _ in range(60):
        *_, infos = env.step({a: backwards for a in env.agents})
        if first is None and any(i["new_static_contacts"] for i in infos.values()):
            first = env.unwrapped.poses
    assert first is not None, "the robots never reached the wall"
    metrics = env.unwrapped.swarm_metrics()
    assert metrics["static_collisions"] >= 2 and metrics["collisions"] == 0
    right = walls_of(env)[1]
    bar_gaps = [bar_segment(p, 0.3325).distance(right) - WALL_RADIUS - 0.02 for p in first]
    assert min(bar_gaps) > 0.02  # the bars themselves were clear of the wall: the robots touched it


def test_poses_are_validated_against_the_walls(walled):
    env = barswarm_v0.parallel_env(scenario=walled, n_bars=2)
    c = env.unwrapped.scenario.wall_axis()
    with pytest.raises(ValueError, match=r"bar 1 touches static body 1 .*clear of the scenario's static bodies"):
        env.reset(options={"poses": [[0.0, 0.0, 0.0], [c - 0.3, 1.0, 0.0]]})
    margin = 0.02 + WALL_RADIUS + env.unwrapped.config.start_margin
    x = c - 0.3325 - margin - 1e-6  # just clear (shapely: the distance is above the margin)
    assert bar_segment((x, 1.0, 0.0), 0.3325).distance(shapely.LineString([(c, -c), (c, c)])) > margin
    env.reset(options={"poses": [[0.0, 0.0, 0.0], [x, 1.0, 0.0]]})


def test_spawned_poses_are_clear_of_the_walls_with_shapely(walled):
    env = barswarm_v0.parallel_env(scenario=walled, n_bars=6)
    for seed in range(5):
        env.reset(seed=seed)
        for pose in env.unwrapped.poses:
            d = min(bar_segment(pose, 0.3325).distance(w) for w in walls_of(env))
            assert d > 0.02 + WALL_RADIUS


def test_observation_block_has_a_named_slice(walled):
    env = barswarm_v0.parallel_env(scenario=walled)
    obs, _ = env.reset(seed=3)
    uw = env.unwrapped
    part = uw.scenario_slices["wall_clearance"]
    assert part == slice(uw.obs_layout.size, uw.obs_layout.size + 1)
    assert env.observation_space("bar_0").shape == (uw.obs_layout.size + 1,)
    for k, a in enumerate(uw.possible_agents):
        expect = min(bar_segment(uw.poses[k], 0.3325).distance(w) for w in walls_of(env)) - WALL_RADIUS - 0.02
        assert obs[a][part][0] == pytest.approx(expect, abs=1e-5)
        assert env.observation_space(a).contains(obs[a])


@pytest.mark.parametrize("embodiment", EMBODIMENTS)
def test_pettingzoo_api_seed_and_max_cycles_tests_pass(walled, embodiment):
    run_pettingzoo_suites({"scenario": walled, "embodiment": embodiment}, api_cycles=60, seed_cycles=100)


def test_pickle_continues_a_walled_episode(walled):
    env, _ = drive_into_wall(walled, steps=10)
    copy = pickle.loads(pickle.dumps(env))
    act = {a: np.array([1.0, 0.2, 0.1], dtype=np.float32) for a in env.agents}
    a, b = env.step(act), copy.step(act)
    np.testing.assert_array_equal(env.unwrapped.poses, copy.unwrapped.poses)
    assert a[4] == b[4] and env.unwrapped.swarm_metrics() == copy.unwrapped.swarm_metrics()


def test_a_reward_override_adds_to_the_reward(walled):
    class Paid(WalledSquare):
        def reward(self, swarm):
            return super().reward(swarm) + np.full(swarm.n_bars, 0.125)

    register("walled_paid", Paid)
    try:
        plain = barswarm_v0.parallel_env(scenario=walled)
        paid = barswarm_v0.parallel_env(scenario="walled_paid")
        for env in (plain, paid):
            env.reset(seed=5)
        act = {a: np.array([0.3, -0.2, 0.5], dtype=np.float32) for a in plain.agents}
        r0, r1 = plain.step(act)[1], paid.step(act)[1]
        assert all(r1[a] - r0[a] == pytest.approx(0.125, abs=1e-12) for a in r0)
    finally:
        unregister("walled_paid")


def test_render_draws_the_walls(walled):
    """Bars by the right wall (the view follows the swarm): the wall is drawn, the plain scenario draws none."""
    require("pygame")
    frames = {}
    for scenario in ("random", walled):
        env = barswarm_v0.parallel_env(scenario=scenario, n_bars=2, spawn_size=2.0, render_mode="rgb_array")
        x = WalledSquare(env.unwrapped.config).wall_axis() - WALL_RADIUS - 0.5
        env.reset(options={"poses": [[x, -0.5, 0.0], [x, 0.5, 0.0]]})
        frames[scenario] = env.render()
        env.close()
    wall = np.all(frames[walled] == STATIC_BODY_COLOUR, axis=-1)
    # the right wall, 2 * WALL_RADIUS thick, crosses the whole 2 m view (600 px): about 30 px x 600 px
    assert wall.sum() > 0.8 * (2 * WALL_RADIUS * 300) * 600
    columns = np.flatnonzero(wall.any(axis=0))
    assert columns.min() > 300  # to the right of the swarm's centre
    assert not np.all(frames["random"] == STATIC_BODY_COLOUR, axis=-1).any()


@pytest.mark.parametrize("embodiment", EMBODIMENTS)
def test_the_static_body_stays_at_rest_and_episodes_repeat(walled, embodiment):
    """pymunk's batch write covers the static body too: it must get zeros, not memory past the buffer."""
    runs = []
    for _ in range(3):
        env = barswarm_v0.parallel_env(scenario=walled, embodiment=embodiment, n_bars=6, spawn_size=1.5)
        env.reset(seed=2)
        for _ in range(40):
            env.step(
                {a: np.array([1.0, 0.5] * 2, dtype=np.float32)[: env.action_space(a).shape[0]] for a in env.agents}
            )
        body = env.unwrapped._world.space.static_body
        assert tuple(body.velocity) == (0.0, 0.0) and body.angular_velocity == 0.0
        assert tuple(body.position) == (0.0, 0.0) and body.angle == 0.0
        runs.append(env.unwrapped.poses)
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


def test_static_axis_distances_match_shapely_for_segments_and_discs():
    rng = np.random.default_rng(4)
    a = rng.uniform(-2, 2, (12, 2))
    b = np.where(np.arange(12)[:, None] % 3 == 0, a, rng.uniform(-2, 2, (12, 2)))  # every third a disc
    statics = StaticBodies(a, b, 0.1)
    poses = np.column_stack((rng.uniform(-2, 2, (20, 2)), rng.uniform(-np.pi, np.pi, 20)))
    h = rng.uniform(0.1, 0.5, 20)
    d = statics.axis_distances(poses, h)
    for k in range(20):
        for s in range(12):
            axis = shapely.Point(a[s]) if s % 3 == 0 else shapely.LineString([a[s], b[s]])
            assert d[k, s] == pytest.approx(bar_segment(poses[k], h[k]).distance(axis), abs=1e-12)


def test_static_bodies_refuse_bad_input():
    with pytest.raises(ValueError, match="radius must be > 0"):
        StaticBodies([[0, 0]], [[1, 0]], 0.0)
    with pytest.raises(ValueError, match="same shape"):
        StaticBodies([[0, 0], [1, 1]], [[1, 0]], 0.1)
    with pytest.raises(ValueError, match="a must be finite"):
        StaticBodies([[np.nan, 0]], [[1, 0]], 0.1)


class Posts(Scenario):
    """Two disc posts (a static pymunk.Circle each) on the x axis at x = 1.2 and 3.0."""

    def static_bodies(self, rng):
        return StaticBodies.discs([[1.2, 0.0], [3.0, 0.0]], 0.1)


def test_a_bar_driven_into_a_disc_post_is_a_static_contact():
    register("posts", Posts)
    try:
        env = barswarm_v0.parallel_env(scenario="posts", n_bars=2)
        env.reset(options={"poses": [[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]]})  # bar 0 heads for post 0
        for _ in range(60):  # 0.75 m to the post at 0.025 m per step
            env.step({a: np.array([1.0, 0.0, 0.0], dtype=np.float32) for a in env.agents})
        m = env.unwrapped.swarm_metrics()
        assert m["static_collisions"] == 1 and m["collisions"] == 0
        assert env.unwrapped.touching_static.tolist() == [True, False]
        gap = bar_segment(env.unwrapped.poses[0], 0.3325).distance(shapely.Point(1.2, 0.0)) - 0.1 - 0.02
        assert abs(gap) < 0.01  # resting on the post's surface
    finally:
        unregister("posts")
