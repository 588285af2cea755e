"""The orchard scenarios: trunks, spawn, observation block, contacts, reward terms, metrics, rendering, API tests."""


import numpy as np
import pytest
import shapely

from barswarm_env import barswarm_v0, kernels, make_config
from barswarm_env.render import STATIC_BODY_COLOUR
from barswarm_env.scenarios.orchard.potential import goal_potential, trunk_barrier
from barswarm_env.scenarios.orchard.scenario import GOAL_COLOUR, TRUNK
from tests.support.optional import require
from tests.support.pettingzoo_suites import run_pettingzoo_suites
from tests.support.shapely_oracle import bar_segment

PRESETS = ("orchard_aggregate", "orchard_transit")
EMBODIMENTS = ("bar", "unicycle")
#: A regular orchard (no jitter, no gaps): rows at y = -4.5, -1.5, 1.5, 4.5, trees at x = -5.25 ... 5.25.
REGULAR = {"trunk_jitter": 0.0, "gap_probability": 0.0}
H = 0.3325


def random_actions(env, rng):
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}


@pytest.mark.parametrize("embodiment", EMBODIMENTS)
@pytest.mark.parametrize("scenario", PRESETS)
def test_pettingzoo_api_seed_and_max_cycles_tests_pass(scenario, embodiment):
    run_pettingzoo_suites({"scenario": scenario, "embodiment": embodiment}, api_cycles=40, seed_cycles=40)


def test_plain_scenarios_keep_their_observation_layout():
    for scenario in ("random", "paper_simulation", "paper_experiment"):
        env = barswarm_v0.parallel_env(scenario=scenario)
        assert env.unwrapped.scenario_slices == {}
        assert env.observation_space("bar_0").shape == (env.unwrapped.obs_layout.size,)


def test_trunks_are_the_planted_rows_and_change_with_the_seed():
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", **REGULAR)
    env.reset(seed=3)
    statics = env.unwrapped.scenario.statics
    assert len(statics) == 4 * 8 and np.all(statics.radius == 0.1)
    np.testing.assert_allclose(np.unique(statics.a[:, 1]), [-4.5, -1.5, 1.5, 4.5])
    np.testing.assert_allclose(np.unique(statics.a[:, 0]), (np.arange(8) - 3.5) * 1.5)
    jittered = barswarm_v0.parallel_env(scenario="orchard_aggregate")
    jittered.reset(seed=3)
    a = jittered.unwrapped.scenario.statics.a.copy()
    jittered.reset(seed=4)
    assert not np.array_equal(a, jittered.unwrapped.scenario.statics.a)
    assert np.abs(a - statics.a).max() <= 0.05


@pytest.mark.parametrize("embodiment", EMBODIMENTS)
def test_spawns_lie_in_the_corridors_or_the_west_headland_clear_of_the_trunks(embodiment):
    for scenario in PRESETS:
        env = barswarm_v0.parallel_env(scenario=scenario, embodiment=embodiment)
        cfg = env.unwrapped.config
        for seed in range(3):
            env.reset(seed=seed)
            poses, statics = env.unwrapped.poses, env.unwrapped.scenario.statics
            gaps = [
                bar_segment(p, H).distance(shapely.Point(c)) - 0.1 - cfg.contact_radius
                for p in poses
                for c in statics.a
            ]
            assert min(gaps) >= 0.5 * cfg.spawn_gap - 1e-12
            x, y = poses[:, 0], poses[:, 1]
            if scenario == "orchard_transit":  # wholly in the west headland: beyond the first trees
                assert np.all(x + H <= -5.25 - 0.1) and np.all(x - H >= -5.25 - 0.1 - 3.0)
            else:  # midpoints between two rows, along the rows
                assert np.all(np.abs(x) <= 5.25)
                assert np.all(np.min(np.abs(y[:, None] - np.array([-4.5, -1.5, 1.5, 4.5])), axis=1) >= 0.1)
                assert np.all(np.abs(y) < 4.5)


def shapely_nearest(pose, centres, radius, reach, m):
    d = np.array([bar_segment(pose, H).distance(shapely.Point(c)) - radius for c in centres])
    ids = [k for k in np.argsort(d, kind="stable") if d[k] <= reach][:m]
    return ids, d[ids]


@pytest.mark.parametrize("embodiment", EMBODIMENTS)
def test_trunk_and_goal_slices_agree_with_shapely(embodiment):
    env = barswarm_v0.parallel_env(scenario="orchard_transit", embodiment=embodiment)
    obs, _ = env.reset(seed=5)
    base, rng = env.unwrapped, np.random.default_rng(0)
    for _ in range(30):
        obs, *_ = env.step(random_actions(env, rng))
    cfg, statics = base.config, base.scenario.statics
    seen = 0
    for k, agent in enumerate(base.possible_agents):
        angle = base.body_angles[k]
        pose = base.poses[k]
        block = obs[agent][base.scenario_slices["trunks"]].reshape(cfg.observed_trunks, TRUNK.size)
        ids, d = shapely_nearest(pose, statics.a, 0.1, cfg.trunk_sensing_radius, cfg.observed_trunks)
        present = block[:, TRUNK.present][:, 0]
        assert present.tolist() == [1.0] * len(ids) + [0.0] * (cfg.observed_trunks - len(ids))
        np.testing.assert_allclose(block[: len(ids), TRUNK.distance][:, 0], d, atol=1e-6)
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        world = block[: len(ids), TRUNK.rel_position] @ rot.T + pose[:2]
        np.testing.assert_allclose(world, statics.a[ids], atol=1e-5)
        assert np.all(block[len(ids) :] == 0.0) and np.all(block[: len(ids), TRUNK.radius] == np.float32(0.1))
        goal = obs[agent][base.scenario_slices["goal"]] @ rot.T + pose[:2]
        np.testing.assert_allclose(goal, base.scenario.goal, atol=1e-5)
        np.testing.assert_allclose(obs[agent][base.scenario_slices["row_direction"]] @ rot.T, [1.0, 0.0], atol=1e-6)
        seen += len(ids)
    assert seen > 0


def test_a_bar_driven_into_a_trunk_is_a_static_contact_and_rests_on_it():
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", n_bars=2, **REGULAR)
    x = -5.25 - 0.1 - 0.02 - 0.17 - H  # end B 0.17 m from the trunk at (-5.25, -1.5)
    env.reset(options={"poses": [[x, -1.5, 0.0], [0.0, 0.0, 0.0]]})
    for _ in range(40):
        _, _, _, _, infos = env.step({a: np.array([1.0, 0.0, 0.0], np.float32) for a in env.agents})
    m = env.unwrapped.swarm_metrics()
    assert m["static_collisions"] == 1 and m["collisions"] == 0
    assert env.unwrapped.touching_static.tolist() == [True, False]
    gap = bar_segment(env.unwrapped.poses[0], H).distance(shapely.Point(-5.25, -1.5)) - 0.1 - 0.02
    assert abs(gap) < 0.01
    assert m["trunk_clearance"] == pytest.approx(gap, abs=1e-6) and m["min_trunk_clearance"] <= gap + 1e-12


def test_unicycle_robots_hitting_a_trunk_are_static_contacts():
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", n_bars=2, embodiment="unicycle", **REGULAR)
    env.reset(options={"poses": [[-5.25 - 0.25, -1.5 + H, np.pi / 2], [0.0, 0.0, np.pi / 2]]})
    backwards = np.array([-1.0, 0.0, -1.0, 0.0], dtype=np.float32)  # the robots face -x: back up towards +x
    hits = 0
    for _ in range(60):
        *_, infos = env.step({a: backwards for a in env.agents})
        hits += infos["bar_0"]["new_static_contacts"]
    m = env.unwrapped.swarm_metrics()
    assert hits >= 1 and m["static_collisions"] == hits and m["collisions"] == 0


def oracle_potential(base):
    """Independent (N,) trunk barrier (shapely distances, M nearest) plus goal attraction of the present state."""
    cfg = base.config
    reach = cfg.trunk_sensing_radius - cfg.contact_radius
    out = np.zeros(cfg.n_bars)
    for k, pose in enumerate(base.poses):
        _, d = shapely_nearest(pose, base.scenario.statics.a, 0.1, cfg.trunk_sensing_radius, cfg.observed_trunks)
        g = np.maximum(d - cfg.contact_radius, cfg.clearance_floor)
        out[k] = np.sum(cfg.trunk_repulsion * (1 / g + g / reach**2 - 2 / reach))
        rx, ry = pose[:2] - base.scenario.goal
        root = np.sqrt(rx**2 + (cfg.goal_lateral_weight * ry) ** 2 + cfg.goal_smoothing**2)
        out[k] += cfg.goal_attraction * (root - cfg.goal_smoothing)
    return out


def test_reward_adds_the_decrease_of_the_trunk_barrier_and_goal_attraction():
    kw = {"scenario": "orchard_transit", "reward_scale": 2.0, "trunk_repulsion": 0.05}
    paid = barswarm_v0.parallel_env(**kw)
    plain = barswarm_v0.parallel_env(**{**kw, "trunk_repulsion": 0.0, "goal_attraction": 0.0})
    paid.reset(seed=2)
    plain.reset(seed=2)
    rng = np.random.default_rng(1)
    before = oracle_potential(paid.unwrapped)
    for _ in range(25):
        act = random_actions(paid, rng)
        r1, r0 = paid.step(act)[1], plain.step(act)[1]
        np.testing.assert_array_equal(paid.unwrapped.poses, plain.unwrapped.poses)  # rewards do not move bars
        after = oracle_potential(paid.unwrapped)
        diff = np.array([r1[a] - r0[a] for a in paid.possible_agents])
        np.testing.assert_allclose(diff, 2.0 * (before - after), atol=1e-9)
        before = after


def test_trunk_barrier_and_goal_gradients_match_finite_differences():
    g = np.array([0.0005, 0.003, 0.05, 0.3, 0.9])
    value, slope = trunk_barrier(g, 0.05, 0.95, 0.001)
    eps = 1e-7
    fd = (trunk_barrier(g + eps, 0.05, 0.95, 0.001)[0] - trunk_barrier(g - eps, 0.05, 0.95, 0.001)[0]) / (2 * eps)
    np.testing.assert_allclose(slope, fd, rtol=1e-5)
    assert trunk_barrier(np.array([0.95, 2.0, np.inf]), 0.05, 0.95, 0.001)[0].tolist() == [0.0, 0.0, 0.0]
    rel = np.array([[3.0, -1.0], [0.1, 0.2]])
    psi, grad = goal_potential(rel, 1.0, 0.5, 3.0)
    for c in range(2):
        step = np.zeros(2)
        step[c] = eps
        fd = (goal_potential(rel + step, 1.0, 0.5, 3.0)[0] - goal_potential(rel - step, 1.0, 0.5, 3.0)[0]) / (2 * eps)
        np.testing.assert_allclose(grad[:, c], fd, rtol=1e-6)


def test_transit_success_needs_every_bar_in_the_goal_and_the_swarm_aggregated():
    env = barswarm_v0.parallel_env(scenario="orchard_transit", n_bars=3, **REGULAR)
    goal = env.unwrapped.scenario.goal
    close = [[goal[0], goal[1] + dy, 0.0] for dy in (-0.15, 0.0, 0.15)]
    env.reset(options={"poses": close})
    m = env.unwrapped.swarm_metrics()
    assert m["goal_reached"] and m["success"] == 1.0 and m["time_to_goal"] == 0.0
    spread = [[goal[0], goal[1] + dy, 0.0] for dy in (-1.2, 0.0, 1.2)]  # inside the disc, diameter 2.4 m > 1 m
    env.reset(options={"poses": spread})
    m = env.unwrapped.swarm_metrics()
    assert not m["goal_reached"] and m["success"] == 0.0 and m["time_to_goal"] == np.inf
    out = [[goal[0], goal[1] + dy, 0.0] for dy in (-0.15, 0.0)] + [[goal[0] + 1.4, goal[1], 0.0]]  # end outside
    env.reset(options={"poses": out})
    assert not env.unwrapped.swarm_metrics()["goal_reached"]
    env.reset(options={"poses": spread})
    for _ in range(3):
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert env.unwrapped.swarm_metrics()["success"] == 0.0


@pytest.mark.parametrize("embodiment", EMBODIMENTS)
def test_rendering_draws_the_trunks_and_the_goal(embodiment):
    env = barswarm_v0.parallel_env(scenario="orchard_transit", embodiment=embodiment, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (600, 600, 3)
    assert np.all(frame == STATIC_BODY_COLOUR, axis=-1).sum() > 32  # 32 trunks, several pixels each
    assert np.all(frame == GOAL_COLOUR, axis=-1).sum() > 100
    aggregate = barswarm_v0.parallel_env(scenario="orchard_aggregate", render_mode="rgb_array")
    aggregate.reset(seed=0)
    assert not np.all(aggregate.render() == GOAL_COLOUR, axis=-1).any()
    env.close()
    aggregate.close()


def test_layout_that_lets_trunks_touch_is_refused_at_construction():
    with pytest.raises(ValueError, match="tree_spacing=0.4 is invalid"):
        barswarm_v0.parallel_env(scenario="orchard_aggregate", tree_spacing=0.4, trunk_jitter=0.1)
    with pytest.raises(ValueError, match="trunk_radius=0.0 is invalid"):
        make_config(trunk_radius=0.0)
    with pytest.raises(TypeError, match="observed_trunks=2.5 is invalid"):
        make_config(observed_trunks=2.5)


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed: only the numpy path exists")
def test_compiled_trunk_kernel_matches_the_numpy_path():
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", gap_probability=0.3)
    env.reset(seed=7)
    scenario, rng = env.unwrapped.scenario, np.random.default_rng(3)
    pos = rng.uniform(-6.0, 6.0, (10, 2))
    pos[:3] = scenario.statics.a[:3] + [0.05, 0.2]  # some right next to a trunk
    angle = rng.uniform(-7.0, 7.0, 10)  # unwrapped body angles
    scenario.compiled = True
    fast = scenario.trunk_view(pos, angle)
    scenario.compiled = False
    slow = scenario.trunk_view(pos, angle)
    np.testing.assert_array_equal(fast[0], slow[0])
    for a, b in zip(fast[1:], slow[1:]):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert (fast[0] >= 0).sum() > 5


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed: only the numpy path exists")
def test_the_steps_trunk_kernel_on_the_state_matches_the_numpy_path():
    """``update``'s compiled call (``trunk_slots_of_state`` on the world's state rows) against the numpy path on
    the same midpoints and unwrapped angles: the same block, barrier and nearest distance, and the barrier's drop
    against a previous phi (times ``reward_scale``) as numpy computes it; without one a zero drop."""
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", gap_probability=0.3, reward_scale=2.0)
    env.reset(seed=7)
    scenario, rng = env.unwrapped.scenario, np.random.default_rng(4)
    state = np.zeros((10, 6))
    state[:, :2] = rng.uniform(-6.0, 6.0, (10, 2))
    state[:3, :2] = scenario.statics.a[:3] + [0.05, 0.2]  # some right next to a trunk
    state[:, 2] = rng.uniform(-7.0, 7.0, 10)  # unwrapped body angles
    state[:, 3:] = rng.normal(0.0, 1.0, (10, 3))  # velocities: not read
    prev = rng.uniform(0.0, 1.0, 10)
    block, phi, drop, nearest = scenario._compiled_state_slots(state, prev)
    assert block.shape == (10, env.unwrapped.config.observed_trunks * TRUNK.size)  # the observation's layout
    block, phi, drop = block.reshape(10, -1, TRUNK.size).copy(), phi.copy(), drop.copy()  # the next call's arrays
    _, first_phi, first_drop, _ = scenario._compiled_state_slots(state, None)
    _, next_phi, _, _ = scenario._compiled_state_slots(state, first_phi)
    assert next_phi is not first_phi  # phi before survives the next step's kernel
    scenario.compiled = False
    ids, dist, *slow = scenario.trunk_view(state[:, :2], state[:, 2])
    for a, b in zip((block, phi, nearest), slow):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(block[..., TRUNK.distance][..., 0], np.where(ids >= 0, dist, 0.0))
    np.testing.assert_array_equal(drop, (prev - phi) * 2.0)
    np.testing.assert_array_equal(first_drop, np.zeros(10))
    assert (ids >= 0).sum() > 5


def test_pickle_continues_an_orchard_episode_bit_for_bit():
    import pickle

    env = barswarm_v0.parallel_env(scenario="orchard_transit", embodiment="unicycle")
    env.reset(seed=11)
    rng = np.random.default_rng(2)
    for _ in range(15):
        env.step(random_actions(env, rng))
    copy = pickle.loads(pickle.dumps(env))
    act = random_actions(env, rng)
    a, b = env.step(act), copy.step(act)
    np.testing.assert_array_equal(env.unwrapped.poses, copy.unwrapped.poses)
    assert a[1] == b[1] and env.unwrapped.swarm_metrics() == copy.unwrapped.swarm_metrics()
    for agent in env.agents:
        np.testing.assert_array_equal(a[0][agent], b[0][agent])


def test_a_learned_policy_fits_the_orchard_observation_with_its_block():
    from training.core.layout import LayoutChecked, LayoutMismatchError

    env = barswarm_v0.parallel_env(scenario="orchard_transit")
    size = env.observation_space("bar_0").shape[0]
    assert size == env.unwrapped.obs_layout.size + 5 * 4 + 2 + 2
    checked = LayoutChecked()
    checked._set_layout({"observation": {"n_slots": 9, "own_size": 4}, "env": {}}, size, "orchard")
    checked.check_env(env)  # fits: the layout plus the scenario's block
    with pytest.raises(LayoutMismatchError, match="expects observations of size"):
        checked.check_env(barswarm_v0.parallel_env(scenario="paper_simulation"))


def test_a_run_trained_on_the_orchard_loads_back_onto_the_orchard(tmp_path):
    """config.json records the whole observation (layout plus the orchard's block), which load_policy checks."""
    require("stable_baselines3")
    import json

    from tests.support.hang import run_module
    from training import load_policy

    run = tmp_path / "run"
    tiny = ["--scenario", "orchard_transit", "--env", "max_cycles=20", "--n-envs", "1", "--n-steps", "16"]
    tiny += ["--batch-size", "32", "--n-epochs", "1", "--total-timesteps", "320", "--eval-freq", "0"]
    proc = run_module("training.train", *tiny, "--checkpoint-freq", "100000", "--no-progress-bar", "--out", str(run))
    assert proc.returncode == 0, proc.stderr
    env = barswarm_v0.parallel_env(scenario="orchard_transit", max_cycles=20)
    size = env.observation_space("bar_0").shape[0]
    assert json.loads((run / "config.json").read_text())["observation"]["size"] == size
    policy = load_policy(run, env=env)
    obs, _ = env.reset(seed=9001)
    actions = policy(obs)
    assert set(actions) == set(env.agents) and all(np.isfinite(a).all() for a in actions.values())
