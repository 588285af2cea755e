"""Tests for the barswarm_v0 PettingZoo environment.

Oracles: pettingzoo.test for the API, shapely for every distance, independent
re-computation (numpy, written here) of the potential J, order parameters,
observation slices and graphs, and plain physics (positions must follow the
commanded velocities, bars must not pass through each other).
"""

from __future__ import annotations

import copy
import math
import pickle
import re
import types
import warnings
from collections import deque

import numpy as np
import pettingzoo
import pytest
import shapely
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

import barswarm_env
from barswarm_env import NEIGHBOR, ObservationLayout, barswarm_v0
from barswarm_env.env import BarSwarmParallelEnv

NON_DEFAULT = dict(
    n_bars=4,
    topology="ring",
    consensus="nematic",
    half_length=[0.2, 0.3, 0.25, 0.4],
    reward="global",
    observed_neighbors=2,
)
KWARGS = [pytest.param({}, id="default"), pytest.param(NON_DEFAULT, id="non_default")]


# ----------------------------------------------------------------- helpers
def segments(poses, half_lengths):
    """shapely LineStrings of bars (x, y, theta) with the given half lengths."""
    poses = np.asarray(poses, float)
    h = np.broadcast_to(np.asarray(half_lengths, float), (len(poses),))[:, None]
    u = np.column_stack((np.cos(poses[:, 2]), np.sin(poses[:, 2])))
    a, b = poses[:, :2] - h * u, poses[:, :2] + h * u
    return shapely.linestrings(np.stack((a, b), axis=1))


def shapely_distance_matrix(poses, half_lengths):
    lines = segments(poses, half_lengths)
    return shapely.distance(lines[:, None], lines[None, :])


def rot_into(vec, angle):
    """Express world vector ``vec`` in a frame rotated by ``angle`` (independent of the package)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s], [-s, c]]) @ np.asarray(vec, float)


def wrapped(theta):
    """(-pi/2, pi/2] by arctan of tan-like construction: independent of geometry.wrap_angle."""
    theta = np.asarray(theta, float)
    out = np.arctan(np.tan(theta))  # (-pi/2, pi/2), differs from theta by k pi
    return np.where(np.isclose(np.abs(out), np.pi / 2), np.pi / 2, out)


def rollout_actions(rng, agents, scale=1.0):
    return {a: (scale * rng.uniform(-1, 1, 3)).astype(np.float32) for a in agents}


def idle(env):
    return {a: np.zeros(3, np.float32) for a in env.agents}


def make(**kwargs):
    return barswarm_v0.parallel_env(**kwargs)


# ------------------------------------------------------------ pettingzoo.test
@pytest.mark.parametrize("kwargs", KWARGS)
def test_parallel_api_test(kwargs):
    parallel_api_test(barswarm_v0.parallel_env(**kwargs), num_cycles=60)


@pytest.mark.parametrize("kwargs", KWARGS)
def test_api_test(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # infinite Box bounds are by design
        api_test(barswarm_v0.env(**kwargs), num_cycles=60)


@pytest.mark.parametrize("kwargs", KWARGS)
def test_max_cycles_test(kwargs):
    mod = types.SimpleNamespace(
        parallel_env=lambda **kw: barswarm_v0.parallel_env(**{**kwargs, **kw}),
        env=lambda **kw: barswarm_v0.env(**{**kwargs, **kw}),
    )
    max_cycles_test(mod)
    if not kwargs:
        max_cycles_test(barswarm_v0)


@pytest.mark.parametrize("kwargs", KWARGS)
def test_seed_test(kwargs):
    seed_test(lambda: barswarm_v0.env(**kwargs), num_cycles=100)
    parallel_seed_test(lambda: barswarm_v0.parallel_env(**kwargs), num_cycles=100)


@pytest.mark.parametrize("kwargs", KWARGS)
def test_render_test(kwargs):
    render_test(lambda render_mode: barswarm_v0.env(render_mode=render_mode, **{**kwargs, "render_size": 128}))


def test_pettingzoo_make():
    par = pettingzoo.make("parallel", barswarm_env.ENV_ID, n_bars=3)
    assert isinstance(par.unwrapped, BarSwarmParallelEnv)
    assert par.unwrapped.config.n_bars == 3
    obs, _ = par.reset(seed=0)
    assert set(obs) == {"bar_0", "bar_1", "bar_2"}
    par.step(idle(par))

    aec = pettingzoo.make("aec", "barswarm/barswarm_v0", n_bars=3)
    assert isinstance(aec, pettingzoo.AECEnv)
    aec.reset(seed=0)
    assert aec.possible_agents == ["bar_0", "bar_1", "bar_2"]
    for agent in aec.agent_iter(6):
        aec.step(aec.action_space(agent).sample())
    assert aec.unwrapped.config.n_bars == 3


# -------------------------------------------------------------- determinism
def run_episode(seed, action_seed, steps, **kwargs):
    env = make(**kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    obs_log, rew_log, pose_log = [obs], [], [env.unwrapped.poses.copy()]
    for _ in range(steps):
        obs, rew, term, trunc, _ = env.step(rollout_actions(rng, env.agents))
        obs_log.append(obs)
        rew_log.append(rew)
        pose_log.append(env.unwrapped.poses.copy())
    return obs_log, rew_log, pose_log


def test_multi_step_determinism():
    kwargs = dict(n_bars=6, max_cycles=300)
    a = run_episode(7, 99, 300, **kwargs)
    b = run_episode(7, 99, 300, **kwargs)
    for obs_a, obs_b in zip(a[0], b[0]):
        assert obs_a.keys() == obs_b.keys()
        for k in obs_a:
            assert np.array_equal(obs_a[k], obs_b[k])
    assert a[1] == b[1]
    for pa, pb in zip(a[2], b[2]):
        assert np.array_equal(pa, pb)
    # the episode actually moved
    assert np.max(np.abs(a[2][-1] - a[2][0])) > 0.1


def test_different_seed_different_start():
    env = make(n_bars=5)
    env.reset(seed=1)
    p1 = env.poses.copy()
    env.reset(seed=2)
    p2 = env.poses.copy()
    env.reset(seed=1)
    p3 = env.poses.copy()
    assert not np.allclose(p1, p2)
    assert np.array_equal(p1, p3)


# ------------------------------------------------------- observation space
@pytest.mark.parametrize("topology", ["complete", "proximity"])
def test_observations_stay_in_space_long_rollout(topology):
    env = make(n_bars=10, topology=topology, max_cycles=500)
    rng = np.random.default_rng(3)
    space = env.observation_space("bar_0")
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        steps = 0
        while env.agents:
            for agent, o in obs.items():
                assert not np.any(np.isnan(o)), (episode, steps, agent)
                assert space.contains(o), (episode, steps, agent, o)
            obs, rew, term, trunc, _ = env.step(rollout_actions(rng, env.agents))
            assert all(np.isfinite(r) for r in rew.values()), (episode, steps, rew)
            steps += 1
        assert steps == 500
        for o in obs.values():
            assert space.contains(o) and not np.any(np.isnan(o))


def test_observation_layout_size():
    for kwargs, n_slots in (
        ({}, 9),
        (dict(n_bars=4, observed_neighbors=2), 2),
        (dict(n_bars=3, observed_neighbors=8), 2),
    ):
        env = make(**kwargs)
        layout = env.unwrapped.obs_layout
        assert isinstance(layout, ObservationLayout)
        assert layout.n_slots == n_slots
        shape = env.observation_space("bar_0").shape
        assert shape == (layout.size,) == (4 + NEIGHBOR.size * n_slots,)
        obs, _ = env.reset(seed=0)
        assert all(o.shape == shape and o.dtype == np.float32 for o in obs.values())
        # the slices tile the vector exactly once
        covered = np.zeros(layout.size, int)
        covered[layout.own_velocity] += 1
        covered[layout.own_half_length] += 1
        covered[layout.neighbors] += 1
        assert np.all(covered == 1)
        slot = np.zeros(NEIGHBOR.size, int)
        for name in ("rel_position", "rel_orientation", "distance", "half_length", "present"):
            slot[getattr(NEIGHBOR, name)] += 1
        assert np.all(slot == 1)


HAND_POSES = np.array([[0.0, 0.0, 0.3], [1.0, 0.5, -0.4], [-0.8, 1.3, 1.2], [2.6, -1.9, -1.5]])
HAND_H = [0.2, 0.3, 0.4, 0.25]


def check_observations(env, obs, expected_neighbors):
    """Compare every agent's observation with values computed here from the poses."""
    layout = env.unwrapped.obs_layout
    poses = env.unwrapped.poses
    h = np.asarray(env.unwrapped.config.half_lengths)
    dmat = shapely_distance_matrix(poses, h)
    for i, agent in enumerate(env.possible_agents):
        o = obs[agent]
        assert o[layout.own_half_length][0] == pytest.approx(h[i], rel=1e-6)
        block = layout.neighbor_block(o)
        assert block.shape == (layout.n_slots, NEIGHBOR.size)
        neigh = sorted(expected_neighbors[i], key=lambda j: dmat[i, j])
        for k in range(layout.n_slots):
            slot = block[k]
            if k >= len(neigh):
                assert np.all(slot == 0), (agent, k, slot)
                continue
            j = neigh[k]
            assert slot[NEIGHBOR.present][0] == 1.0
            assert slot[NEIGHBOR.distance][0] == pytest.approx(dmat[i, j], rel=1e-5, abs=1e-6), (agent, k, j)
            assert slot[NEIGHBOR.half_length][0] == pytest.approx(h[j], rel=1e-6), (agent, k, j)
            rel = rot_into(poses[j, :2] - poses[i, :2], poses[i, 2])
            np.testing.assert_allclose(slot[NEIGHBOR.rel_position], rel, rtol=1e-5, atol=1e-6)
            dth = poses[j, 2] - poses[i, 2]
            np.testing.assert_allclose(slot[NEIGHBOR.rel_orientation], [math.sin(dth), math.cos(dth)], atol=1e-6)


def test_observation_slices_hand_built_complete():
    env = make(n_bars=4, half_length=HAND_H, observed_neighbors=3)
    obs, _ = env.reset(seed=0, options={"poses": HAND_POSES})
    np.testing.assert_allclose(env.poses, HAND_POSES, atol=1e-12)
    layout = env.unwrapped.obs_layout
    for o in obs.values():
        np.testing.assert_array_equal(o[layout.own_velocity], 0.0)  # at rest after reset
    expected = {i: [j for j in range(4) if j != i] for i in range(4)}
    check_observations(env, obs, expected)
    # nearest first, checked directly on the slot distances
    for o in obs.values():
        dist = layout.neighbor_block(o)[:, NEIGHBOR.distance][:, 0]
        assert np.all(np.diff(dist) > 0)


def test_observation_slices_fewer_slots_than_neighbours():
    env = make(n_bars=4, half_length=HAND_H, observed_neighbors=2)
    obs, _ = env.reset(seed=0, options={"poses": HAND_POSES})
    dmat = shapely_distance_matrix(HAND_POSES, HAND_H)
    expected = {i: sorted((j for j in range(4) if j != i), key=lambda j: dmat[i, j])[:2] for i in range(4)}
    check_observations(env, obs, expected)


def test_observation_empty_slots_ring():
    env = make(n_bars=5, topology="ring", half_length=[0.2, 0.25, 0.3, 0.35, 0.4], observed_neighbors=4)
    poses = np.array([[0.0, 0.0, 0.1], [1.2, 0.1, 0.5], [0.3, 1.5, -0.9], [-1.4, 0.8, 1.4], [-0.5, -1.6, 0.0]])
    obs, _ = env.reset(seed=0, options={"poses": poses})
    layout = env.unwrapped.obs_layout
    assert layout.n_slots == 4
    expected = {i: [(i - 1) % 5, (i + 1) % 5] for i in range(5)}
    check_observations(env, obs, expected)
    for o in obs.values():
        present = layout.neighbor_block(o)[:, NEIGHBOR.present][:, 0]
        np.testing.assert_array_equal(present, [1, 1, 0, 0])


def test_observation_own_velocity_in_body_frame():
    env = make(n_bars=2, half_length=0.3)
    poses = np.array([[0.0, 0.0, 0.6], [3.0, 3.0, -1.0]])
    env.reset(seed=0, options={"poses": poses})
    action = np.array([0.6, -0.4, 0.0], np.float32)
    for _ in range(5):
        before = env.unwrapped.poses.copy()
        obs, *_ = env.step({"bar_0": action, "bar_1": np.zeros(3, np.float32)})
    cfg = env.unwrapped.config
    v = obs["bar_0"][env.unwrapped.obs_layout.own_velocity]
    # the commanded body-frame velocity (steady state) ...
    np.testing.assert_allclose(v[:2], action[:2] * cfg.max_speed, rtol=0.05, atol=0.01)
    # ... and the world velocity from the change of position over the last step, in the body frame
    after = env.unwrapped.poses
    v_fd = rot_into((after[0, :2] - before[0, :2]) / cfg.dt, after[0, 2])
    np.testing.assert_allclose(v[:2], v_fd, rtol=0.02, atol=0.005)
    assert abs(v[2]) < 0.05
    np.testing.assert_allclose(obs["bar_1"][env.unwrapped.obs_layout.own_velocity], 0.0, atol=1e-9)


def test_docstring_table_matches_layout():
    doc = BarSwarmParallelEnv.__doc__
    lines = [line.strip("\n") for line in doc.splitlines()]
    rules = [k for k, line in enumerate(lines) if re.fullmatch(r"\s*=+(\s+=+)+\s*", line)]
    assert len(rules) >= 3, "observation table not found in the class docstring"
    start, header_end, end = rules[:3]
    rule = lines[start]
    cols = [m.span() for m in re.finditer(r"=+", rule)]
    assert lines[start + 1][cols[0][0] : cols[0][1]].strip() == "slice"
    rows = []
    for line in lines[header_end + 1 : end]:
        name_field = line[cols[0][0] : cols[0][1]]
        size_field = line[cols[1][0] : cols[1][1]].strip()
        rows.append((name_field.strip(), name_field.startswith("  "), size_field))
    top = [(n, s) for n, sub, s in rows if not sub]
    sub = [(n, s) for n, sub_, s in rows if sub_]
    assert [n for n, _ in top] == ["own_velocity", "own_half_length", "neighbors"]
    assert {n for n, _ in sub} == {"rel_position", "rel_orientation", "distance", "half_length", "present"}

    env = make()
    layout = env.unwrapped.obs_layout
    k = layout.n_slots
    total = 0
    for name, size in top:
        sl = getattr(layout, name)
        assert isinstance(sl, slice), name
        n = eval(size, {"K": k})  # "3", "1", "7 * K"
        assert sl.stop - sl.start == n, name
        total += n
    assert total == layout.size == env.observation_space("bar_0").shape[0]
    slot_total = 0
    for name, size in sub:
        sl = getattr(NEIGHBOR, name)
        assert sl.stop - sl.start == int(size), name
        slot_total += int(size)
    assert slot_total == NEIGHBOR.size
    assert f"{NEIGHBOR.size} * n_slots" in doc and f"{layout.own_size} + " in doc


# ------------------------------------------------------------------ rewards
def j_independent(poses, half_lengths, edges, cfg):
    """The paper's J (sign-fixed consensus) from shapely distances, written here."""
    lines = segments(poses, half_lengths)
    theta = wrapped(poses[:, 2])
    total = 0.0
    for i, j in edges:
        d = float(lines[i].distance(lines[j]))
        x = theta[i] - theta[j]
        phi = {"paper": 1 - math.cos(x), "nematic": (1 - math.cos(2 * x)) / 4, "none": 0.0}[cfg.consensus]
        total += cfg.attraction * d * d / 2 + cfg.repulsion / d + cfg.consensus_gain * phi
    return total


def complete_pairs(n):
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def ring_pairs(n):
    return sorted({tuple(sorted((i, (i + 1) % n))) for i in range(n)})


@pytest.mark.parametrize("reward_scale", [1.0, 2.5])
def test_potential_reward_telescopes(reward_scale):
    env = make(n_bars=6, reward="potential", reward_scale=reward_scale, max_cycles=150)
    env.reset(seed=4)
    j0 = env.swarm_metrics()["lyapunov"]
    rng = np.random.default_rng(4)
    total = 0.0
    while env.agents:
        _, rew, *_ = env.step(rollout_actions(rng, env.agents, scale=0.5))
        total += sum(rew.values())
    m = env.swarm_metrics()
    assert m["collisions"] == 0, "precondition: an episode without contacts"
    assert total == pytest.approx(reward_scale * (j0 - m["lyapunov"]), rel=1e-9, abs=1e-12)
    assert abs(j0 - m["lyapunov"]) > 1e-3  # the potential did change


def test_global_reward_is_shared_and_equals_mean_of_potential_rewards():
    runs = {}
    for mode in ("potential", "global"):
        env = make(n_bars=5, reward=mode)
        env.reset(seed=5)
        rng = np.random.default_rng(5)
        runs[mode] = [env.step(rollout_actions(rng, env.agents))[1] for _ in range(40)]
    for pot, glob in zip(runs["potential"], runs["global"]):
        values = list(glob.values())
        assert len(set(values)) == 1
        assert values[0] == pytest.approx(np.mean(list(pot.values())), rel=1e-12, abs=1e-15)
    assert len({tuple(r.values()) for r in runs["potential"]}) > 1


def head_on_side_by_side(theta=0.0, gap=0.4, **kwargs):
    """Two parallel bars gap apart (midpoints), commanded to close sideways at full speed."""
    nrm = np.array([-math.sin(theta), math.cos(theta)])
    poses = np.array([[*(-0.5 * gap * nrm), theta], [*(0.5 * gap * nrm), theta]])
    actions = {"bar_0": np.array([0, 1, 0], np.float32), "bar_1": np.array([0, -1, 0], np.float32)}
    return poses, actions, nrm


def test_collision_penalty_lowers_reward():
    poses, actions, _ = head_on_side_by_side()
    rewards = {}
    contacts = {}
    for penalty in (0.0, 1.0, 3.0):
        env = make(n_bars=2, collision_penalty=penalty)
        env.reset(seed=0, options={"poses": poses})
        rewards[penalty] = [env.step(actions)[1] for _ in range(20)]
        contacts[penalty] = env.swarm_metrics()["collisions"]
    assert contacts[0.0] == contacts[1.0] == contacts[3.0] >= 1
    for penalty in (1.0, 3.0):
        diffs = np.array([[r[a] - r0[a] for a in ("bar_0", "bar_1")] for r, r0 in zip(rewards[penalty], rewards[0.0])])
        assert np.all(diffs <= 1e-12)
        # each contact costs each of its two bars the penalty, once
        np.testing.assert_allclose(diffs.sum(axis=0), -penalty * contacts[penalty], rtol=1e-9)
        assert np.min(diffs) <= -penalty + 1e-9


# ------------------------------------------------------------ swarm_metrics
@pytest.mark.parametrize(
    "kwargs, pairs",
    [
        (dict(n_bars=6), complete_pairs),
        (dict(n_bars=6, consensus="nematic"), complete_pairs),
        (dict(n_bars=6, consensus="none", attraction=0.7, repulsion=0.05), complete_pairs),
        (
            dict(n_bars=7, topology="ring", half_length=[0.2, 0.3, 0.25, 0.4, 0.35, 0.3, 0.2], consensus_gain=2.0),
            ring_pairs,
        ),
    ],
)
def test_swarm_metrics_against_independent_computation(kwargs, pairs):
    env = make(**kwargs)
    env.reset(seed=6)
    cfg = env.unwrapped.config
    h = np.asarray(cfg.half_lengths)
    n = cfg.n_bars
    rng = np.random.default_rng(6)
    for step in range(4):
        if step:
            for _ in range(15):
                env.step(rollout_actions(rng, env.agents))
        poses = env.unwrapped.poses
        assert np.all(poses[:, 2] > -np.pi / 2) and np.all(poses[:, 2] <= np.pi / 2)
        k = (env.unwrapped.body_angles - poses[:, 2]) / np.pi  # wrapped = physical angle + k pi
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)
        m = env.swarm_metrics()
        assert m["lyapunov"] == pytest.approx(j_independent(poses, h, pairs(n), cfg), rel=1e-9)
        dmat = shapely_distance_matrix(poses, h)
        off = dmat[~np.eye(n, dtype=bool)]
        assert m["diameter"] == pytest.approx(off.max(), abs=1e-9)
        assert m["min_distance"] == pytest.approx(off.min(), abs=1e-9)
        theta = poses[:, 2]
        assert m["polar_order"] == pytest.approx(abs(np.mean(np.exp(1j * theta))), abs=1e-12)
        assert m["nematic_order"] == pytest.approx(abs(np.mean(np.exp(2j * theta))), abs=1e-12)
        bound = n * ((cfg.repulsion / cfg.attraction) ** (1 / 3) + 2 * max(h))
        assert m["cohesion_bound"] == pytest.approx(bound, rel=1e-12)
        assert m["cohesion_holds"] == (off.max() <= bound)
        assert m["time"] == pytest.approx(15 * step * cfg.dt)


def test_cohesion_bound_paper_numbers():
    env = make(attraction=1.0, repulsion=0.008, n_bars=10)
    # (b/a)^(1/3) = 0.2, 2h = 0.665 (paper): 10 * 0.865
    assert env.unwrapped.config.half_length == pytest.approx(0.665 / 2)
    env.reset(seed=0)
    assert env.swarm_metrics()["cohesion_bound"] == pytest.approx(8.65, rel=1e-12)


# -------------------------------------------------------------------- graphs
def check_adjacency_matrix(adj, n):
    adj = np.asarray(adj)
    assert adj.shape == (n, n)
    assert set(np.unique(adj).tolist()) <= {0, 1}
    assert np.array_equal(adj, adj.T)
    assert np.all(np.diag(adj) == 0)


def connected(adj):
    n = len(adj)
    seen, queue = {0}, deque([0])
    while queue:
        i = queue.popleft()
        for j in np.nonzero(adj[i])[0]:
            if j not in seen:
                seen.add(int(j))
                queue.append(int(j))
    return len(seen) == n


def test_adjacency_complete_and_ring():
    env = make(n_bars=6)
    env.reset(seed=0)
    adj = env.unwrapped.adjacency
    check_adjacency_matrix(adj, 6)
    assert np.array_equal(adj, 1 - np.eye(6, dtype=int))
    for n in (3, 4, 7):
        env = make(n_bars=n, topology="ring")
        env.reset(seed=0)
        adj = env.unwrapped.adjacency
        check_adjacency_matrix(adj, n)
        expected = np.zeros((n, n), int)
        for i in range(n):
            expected[i, (i + 1) % n] = expected[(i + 1) % n, i] = 1
        assert np.array_equal(adj, expected)
        assert sorted(map(tuple, env.unwrapped.edges.tolist())) == ring_pairs(n)


def test_adjacency_random_connected_and_fixed_per_episode():
    graphs = set()
    for seed in range(25):
        env = make(n_bars=8, topology="random", edge_probability=0.1)
        env.reset(seed=seed)
        adj = env.unwrapped.adjacency
        check_adjacency_matrix(adj, 8)
        assert connected(adj), seed
        graphs.add(adj.tobytes())
        rng = np.random.default_rng(seed)
        for _ in range(5):
            env.step(rollout_actions(rng, env.agents))
            assert np.array_equal(env.unwrapped.adjacency, adj)
        env2 = make(n_bars=8, topology="random", edge_probability=0.1)
        env2.reset(seed=seed)
        assert np.array_equal(env2.unwrapped.adjacency, adj)
    assert len(graphs) > 5


def test_adjacency_random_edge_probability_extremes():
    for seed in range(10):
        env = make(n_bars=9, topology="random", edge_probability=0.0)
        env.reset(seed=seed)
        adj = env.unwrapped.adjacency
        assert connected(adj) and adj.sum() // 2 == 8  # a spanning tree
        env = make(n_bars=9, topology="random", edge_probability=1.0)
        env.reset(seed=seed)
        assert np.array_equal(env.unwrapped.adjacency, 1 - np.eye(9, dtype=int))


@pytest.mark.parametrize("radius", [0.5, 1.0, 2.5])
def test_adjacency_proximity_matches_shapely(radius):
    env = make(n_bars=10, topology="proximity", interaction_radius=radius)
    env.reset(seed=8)
    rng = np.random.default_rng(8)
    h = env.unwrapped.config.half_lengths
    seen_edges = 0
    for step in range(40):
        adj = env.unwrapped.adjacency
        check_adjacency_matrix(adj, 10)
        dmat = shapely_distance_matrix(env.unwrapped.poses, h)
        expected = (dmat <= radius).astype(int)
        np.fill_diagonal(expected, 0)
        assert np.array_equal(adj, expected), step
        seen_edges += adj.sum()
        env.step(rollout_actions(rng, env.agents))
    assert seen_edges > 0


def test_proximity_observation_present_iff_within_radius():
    env = make(n_bars=10, topology="proximity", interaction_radius=1.0)
    obs, _ = env.reset(seed=9)
    layout = env.unwrapped.obs_layout
    dmat = shapely_distance_matrix(env.unwrapped.poses, env.unwrapped.config.half_lengths)
    for i, agent in enumerate(env.possible_agents):
        block = layout.neighbor_block(obs[agent])
        n_near = int(np.sum(dmat[i] <= 1.0) - 1)
        np.testing.assert_array_equal(block[:, NEIGHBOR.present][:, 0], [1] * n_near + [0] * (layout.n_slots - n_near))
        dist = block[:n_near, NEIGHBOR.distance][:, 0]
        np.testing.assert_allclose(np.sort(dist), np.sort(dmat[i][(dmat[i] <= 1.0) & (np.arange(10) != i)]), rtol=1e-5)


# -------------------------------------------------------- reset validation
def test_reset_poses_validation():
    env = make(n_bars=3)
    good = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 2.0, 0.0]])
    env.reset(options={"poses": good})
    np.testing.assert_allclose(env.poses, good)
    with pytest.raises(ValueError, match=r"shape"):
        env.reset(options={"poses": good[:2]})
    with pytest.raises(ValueError, match=r"shape"):
        env.reset(options={"poses": good[:, :2]})
    bad = good.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"not finite"):
        env.reset(options={"poses": bad})
    bad = good.copy()
    bad[2, 0] = np.inf
    with pytest.raises(ValueError, match=r"not finite"):
        env.reset(options={"poses": bad})
    crossing = good.copy()
    crossing[1] = (0.0, 0.0, np.pi / 2)
    with pytest.raises(ValueError, match=r"bars 0 and 1 overlap"):
        env.reset(options={"poses": crossing})
    too_close = good.copy()
    too_close[2] = (0.0, 1.0 + 1.5 * env.unwrapped.config.bar_radius, 0.0)  # closer than 2 r
    with pytest.raises(ValueError, match=r"bars 1 and 2 overlap"):
        env.reset(options={"poses": too_close})
    with pytest.warns(UserWarning, match=r"foo"):  # ignored, as PettingZoo's api_test expects
        env.reset(options={"foo": 1})


# ----------------------------------------------------------------- actions
def test_invalid_actions_raise():
    env = make(n_bars=3, max_cycles=3)
    env.reset(seed=0)
    base = idle(env)
    for value in (np.nan, np.inf, -np.inf):
        acts = dict(base, bar_1=np.array([0.0, value, 0.0]))
        with pytest.raises(ValueError, match=r"bar_1"):
            env.step(acts)
    for shape in ((2,), (4,), (1, 3), ()):
        acts = dict(base, bar_2=np.zeros(shape))
        with pytest.raises(ValueError, match=r"bar_2.*shape"):
            env.step(acts)
    acts = dict(base)
    del acts["bar_0"]
    with pytest.raises(ValueError, match=r"bar_0"):
        env.step(acts)
    with pytest.raises(ValueError, match=r"bar_99"):
        env.step(dict(base, bar_99=np.zeros(3)))
    # nothing above advanced the episode
    for _ in range(3):
        env.step(idle(env))
    assert env.agents == []
    with pytest.raises(ValueError, match=r"reset"):
        env.step(base)


def test_out_of_range_actions_are_clipped():
    big = {
        "bar_0": np.array([5.0, -7.0, 3.0]),
        "bar_1": np.array([-2.0, 0.5, -9.0]),
        "bar_2": np.array([0.2, 1e6, -0.3]),
    }
    clipped = {k: np.clip(v, -1.0, 1.0) for k, v in big.items()}
    results = []
    for acts in (big, clipped):
        env = make(n_bars=3)
        env.reset(seed=11)
        trace = []
        for _ in range(10):
            obs, rew, *_ = env.step(acts)
            trace.append((env.unwrapped.poses.copy(), obs, rew))
        results.append(trace)
    for (p_a, o_a, r_a), (p_b, o_b, r_b) in zip(*results):
        assert np.array_equal(p_a, p_b)
        assert r_a == r_b
        assert all(np.array_equal(o_a[k], o_b[k]) for k in o_a)


# ------------------------------------------------------------------ config
@pytest.mark.parametrize(
    "kwargs, exc, pattern",
    [
        (dict(n_bars=1), ValueError, r"n_bars=1\b"),
        (dict(n_bars=2.5), TypeError, r"n_bars=2\.5"),
        (dict(n_bars=True), TypeError, r"n_bars=True"),
        (dict(half_length=-1), ValueError, r"half_length=-1"),
        (dict(half_length=0), ValueError, r"half_length=0"),
        (dict(n_bars=3, half_length=[0.3, 0.3]), ValueError, r"half_length=\[0\.3, 0\.3\]"),
        (dict(n_bars=2, half_length=[0.3, -0.3]), ValueError, r"half_length=-0\.3"),
        (dict(half_length="long"), TypeError, r"half_length='long'"),
        (dict(consensus="foo"), ValueError, r"consensus='foo'"),
        (dict(topology="bar"), ValueError, r"topology='bar'"),
        (dict(reward="money"), ValueError, r"reward='money'"),
        (dict(dt=0), ValueError, r"dt=0"),
        (dict(dt=-0.1), ValueError, r"dt=-0\.1"),
        (dict(dt=float("nan")), ValueError, r"dt=nan"),
        (dict(substeps=0), ValueError, r"substeps=0"),
        (dict(bar_radius=0.3325), ValueError, r"bar_radius=0\.3325"),
        (dict(bar_radius=0.5), ValueError, r"bar_radius=0\.5"),
        (dict(half_length=[0.3, 0.01], n_bars=2), ValueError, r"bar_radius=0\.02"),
        (dict(max_speed=5.0), ValueError, r"max_speed=5\.0"),
        (dict(substeps=1), ValueError, r"substeps=1\b"),
        (dict(max_turn_rate=20.0), ValueError, r"max_turn_rate=20\.0"),
        (dict(edge_probability=1.5), ValueError, r"edge_probability=1\.5"),
        (dict(scenario="paper"), ValueError, r"scenario='paper'"),
    ],
)
def test_config_rejects_bad_values(kwargs, exc, pattern):
    with pytest.raises(exc, match=pattern):
        make(**kwargs)


def test_anti_tunnelling_rule_boundary():
    """Documented rule: (sqrt(2) max_speed + max_turn_rate max(h)) dt / substeps <= max_step_travel bar_radius."""
    # a fast turn: this rule binds before the bars' max_step_translation (sqrt(2) max_speed dt / substeps)
    max_speed, turn, h, dt, r, fraction = 0.5, 20.0, 0.3325, 0.05, 0.02, 0.75
    needed = math.ceil((math.sqrt(2) * max_speed + turn * h) * dt / (fraction * r))  # smallest legal substeps
    make(max_speed=max_speed, max_turn_rate=turn, substeps=needed)
    with pytest.raises(ValueError, match=r"max_step_travel .*substeps"):
        make(max_speed=max_speed, max_turn_rate=turn, substeps=needed - 1)
    # per-bar half lengths: the longest bar counts
    # (max_torque: a 0.6 m half length needs torque_hold * max_force * 0.6 = 6)
    make(n_bars=2, half_length=[0.3, 0.6], max_turn_rate=1.5, max_speed=0.5, substeps=7, max_torque=6.0)
    with pytest.raises(ValueError, match=r"max_step_travel"):
        make(n_bars=2, half_length=[0.3, 0.6], max_turn_rate=1.5, max_speed=0.5, substeps=3, max_torque=6.0)


def test_unknown_keyword_suggests_closest_field():
    with pytest.raises(TypeError, match=r"'n_bar'.*did you mean 'n_bars'"):
        make(n_bar=4)
    with pytest.raises(TypeError, match=r"did you mean 'topology'"):
        make(topolgy="ring")


def test_config_reflects_kwargs_and_presets():
    env = make(**NON_DEFAULT, dt=0.04, repulsion=0.05)
    cfg = env.unwrapped.config
    assert cfg.n_bars == 4 and cfg.topology == "ring" and cfg.consensus == "nematic"
    assert cfg.reward == "global" and cfg.observed_neighbors == 2
    assert tuple(cfg.half_length) == (0.2, 0.3, 0.25, 0.4)
    np.testing.assert_array_equal(cfg.half_lengths, [0.2, 0.3, 0.25, 0.4])
    assert cfg.dt == 0.04 and cfg.repulsion == 0.05
    assert env.possible_agents == ["bar_0", "bar_1", "bar_2", "bar_3"]
    assert barswarm_env.make_config(**cfg.to_dict()) == cfg

    sim = make(scenario="paper_simulation")
    assert sim.unwrapped.config.n_bars == 10
    exp = make(scenario="paper_experiment")
    assert exp.unwrapped.config.n_bars == 3
    for env in (sim, exp):
        assert 2 * env.unwrapped.config.half_length == pytest.approx(0.665)  # paper: 2h = 0.665 m
        obs, _ = env.reset(seed=0)
        assert len(obs) == env.unwrapped.config.n_bars
    assert make(scenario="paper_experiment", n_bars=5).unwrapped.config.n_bars == 5


# ------------------------------------------------------------------ physics
def segment_gap(env):
    p = env.unwrapped.poses
    return float(shapely_distance_matrix(p, env.unwrapped.config.half_lengths)[0, 1])


def drive_pair(poses, actions, steps=40, **kwargs):
    env = make(n_bars=2, **kwargs)
    env.reset(seed=0, options={"poses": poses})
    trace = [(env.unwrapped.poses.copy(), segment_gap(env))]
    for _ in range(steps):
        env.step(actions)
        trace.append((env.unwrapped.poses.copy(), segment_gap(env)))
    return env, trace


def overlap_tolerance(cfg):
    # two bars closing at full speed travel 2 * max_speed * physics_dt per substep
    return 2 * cfg.max_speed * cfg.physics_dt + 1e-3


@pytest.mark.parametrize("theta", [0.0, 0.7, np.pi / 2])
def test_contact_side_by_side_head_on(theta):
    poses, actions, nrm = head_on_side_by_side(theta)
    env, trace = drive_pair(poses, actions)
    cfg = env.unwrapped.config
    m = env.swarm_metrics()
    assert m["collisions"] >= 1
    assert m["steps_in_contact"] >= 1
    assert m["in_contact"]
    assert env.unwrapped.touching.all()
    gaps = np.array([g for _, g in trace])
    assert gaps.min() >= 2 * cfg.bar_radius - overlap_tolerance(cfg)
    order = np.array([(p[1, :2] - p[0, :2]) @ nrm for p, _ in trace])
    assert np.all(order > 0), "the bars passed through each other"
    assert gaps[-1] < 2 * cfg.bar_radius + 0.01  # they did get to each other


@pytest.mark.parametrize("flip", [False, True], ids=["same_heading", "opposite_heading"])
@pytest.mark.parametrize("theta", [0.0, 0.5, np.pi / 2, -1.0])
def test_contact_end_to_end_head_on(theta, flip):
    """Colinear bars driven end-first into each other at full speed."""
    u = np.array([math.cos(theta), math.sin(theta)])
    th1 = theta + (np.pi if flip else 0.0)  # a physical angle outside (-pi/2, pi/2] is allowed
    poses = np.array([[*(-0.5 * u), theta], [*(0.5 * u), th1]])
    # forward is along each bar's own +x axis: bar 1 flipped moves towards -u with forward = +1
    actions = {"bar_0": np.array([1, 0, 0], np.float32), "bar_1": np.array([1 if flip else -1, 0, 0], np.float32)}
    env, trace = drive_pair(poses, actions)
    cfg = env.unwrapped.config
    m = env.swarm_metrics()
    gaps = np.array([g for _, g in trace])
    order = np.array([(p[1, :2] - p[0, :2]) @ u for p, _ in trace])
    assert m["collisions"] >= 1 and m["steps_in_contact"] >= 1
    assert np.all(order > 0), f"the bars passed through each other: along-axis offsets {order.round(3).tolist()}"
    assert gaps.min() >= 2 * cfg.bar_radius - overlap_tolerance(cfg), gaps.min()


def test_idle_actions_keep_bars_still():
    env = make(n_bars=10)
    env.reset(seed=12)
    p0 = env.unwrapped.poses.copy()
    for _ in range(100):
        env.step(idle(env))
    assert np.max(np.abs(env.unwrapped.poses - p0)) < 1e-9
    assert env.swarm_metrics()["collisions"] == 0
    # also after motion: once commands stop, the bars stop within a few steps
    rng = np.random.default_rng(12)
    for _ in range(20):
        env.step(rollout_actions(rng, env.agents))
    for _ in range(5):
        env.step(idle(env))
    p1 = env.unwrapped.poses.copy()
    for _ in range(20):
        env.step(idle(env))
    assert np.max(np.abs(env.unwrapped.poses[:, :2] - p1[:, :2])) < 1e-3


@pytest.mark.parametrize("theta", [0.0, 0.9, -1.3, np.pi / 2])
def test_forward_command_moves_along_axis_at_max_speed(theta):
    poses = np.array([[0.0, 0.0, theta], [4.0, 4.0, 0.0]])
    env = make(n_bars=2)
    env.reset(seed=0, options={"poses": poses})
    cfg = env.unwrapped.config
    u = np.array([math.cos(theta), math.sin(theta)])
    acts = {"bar_0": np.array([1, 0, 0], np.float32), "bar_1": np.zeros(3, np.float32)}
    prev = env.unwrapped.poses.copy()
    for step in range(10):
        env.step(acts)
        now = env.unwrapped.poses.copy()
        if step >= 1:
            v = (now[0, :2] - prev[0, :2]) / cfg.dt
            assert np.linalg.norm(v) == pytest.approx(cfg.max_speed, rel=0.10)
            assert v @ u == pytest.approx(cfg.max_speed, rel=0.10)
            assert abs(u[0] * v[1] - u[1] * v[0]) < 0.05 * cfg.max_speed
            assert abs(wrapped(now[0, 2] - theta)) < 1e-3
        prev = now
    # sideways and turning commands: across the axis, and at max_turn_rate
    acts = {"bar_0": np.array([0, -1, 0], np.float32), "bar_1": np.zeros(3, np.float32)}
    env.reset(seed=0, options={"poses": poses})
    for _ in range(3):
        env.step(acts)
    before = env.unwrapped.poses.copy()
    env.step(acts)
    v = (env.unwrapped.poses[0, :2] - before[0, :2]) / cfg.dt
    np.testing.assert_allclose(v, -cfg.max_speed * np.array([-u[1], u[0]]), atol=0.1 * cfg.max_speed)
    acts = {"bar_0": np.array([0, 0, 0.5], np.float32), "bar_1": np.zeros(3, np.float32)}
    env.reset(seed=0, options={"poses": poses})
    for _ in range(3):
        env.step(acts)
    a0 = env.unwrapped.body_angles[0]
    env.step(acts)
    omega = (env.unwrapped.body_angles[0] - a0) / cfg.dt
    assert omega == pytest.approx(0.5 * cfg.max_turn_rate, rel=0.10)


# -------------------------------------------------------- pickle / deepcopy
@pytest.mark.parametrize("kwargs", KWARGS)
def test_pickle_and_deepcopy(kwargs):
    env = barswarm_v0.parallel_env(**kwargs)
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert isinstance(clone, BarSwarmParallelEnv)
        assert clone is not env
        assert clone.config == env.config
        assert clone.possible_agents == env.possible_agents
        assert clone.observation_space("bar_0") == env.observation_space("bar_0")
        obs_a, _ = env.reset(seed=3)
        obs_b, _ = clone.reset(seed=3)
        assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)
    cfg_env = barswarm_v0.parallel_env(config=barswarm_env.make_config(n_bars=3), half_length=0.25)
    clone = pickle.loads(pickle.dumps(cfg_env))
    assert clone.config == cfg_env.config and clone.config.half_length == 0.25


def test_step_dicts_are_the_callers_to_keep():
    """What ``step`` returns is not changed by later steps or by the caller's edits of another step's dicts:
    kept observations stay as they were, every agent's info is its own dict, termination and truncation
    tables are separate objects (the step builds them from shared templates)."""
    env = barswarm_v0.parallel_env(n_bars=4, max_cycles=50).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    act = lambda: {a: rng.uniform(-1, 1, 3) for a in env.agents}  # noqa: E731
    obs, _, term, trunc, infos = env.step(act())
    kept = {a: o.copy() for a, o in obs.items()}
    assert term is not trunc and len({id(i) for i in infos.values()}) == len(infos)
    infos["bar_0"]["new_contacts"] = 99
    term["bar_1"] = True
    for _ in range(5):
        later_obs, _, later_term, _, later_infos = env.step(act())
        assert not any(np.shares_memory(later_obs[a], obs[a]) for a in obs)
        assert later_infos["bar_0"]["new_contacts"] != 99 and later_term["bar_1"] is False
        assert later_infos["bar_1"] == {"new_contacts": later_infos["bar_1"]["new_contacts"], "new_static_contacts": 0}
    for a in obs:
        np.testing.assert_array_equal(obs[a], kept[a])
    _, reset_infos = env.reset(seed=1)
    reset_infos["bar_0"]["new_contacts"] = 5
    assert env.reset(seed=1)[1]["bar_0"] == {"new_contacts": 0, "new_static_contacts": 0}
