"""Episodes that do not depend on what ran before them, and records that a rejected call leaves intact.

Issue-12 items: clean resets after any history (1), a rejected reset loses nothing (2),
metrics that are a pure read (4), reset infos shaped like step infos (10), and a clear
"call reset() first" before any episode (12).
"""

import copy
import pickle

import numpy as np
import pytest

from barswarm_env import ResetNeeded, barswarm_v0
from barswarm_env.metrics import time_to_aggregate
from baselines.swarm_law import SwarmLawPolicy

TOPOLOGIES = ("complete", "ring", "random", "proximity")


def inward_actions(env) -> dict:
    """Every bar driven at full speed towards the swarm's centre: a contact-heavy history."""
    base = env.unwrapped
    pos = base.poses[:, :2]
    heading = pos.mean(axis=0) - pos
    angle = base.body_angles
    fwd = np.cos(angle) * heading[:, 0] + np.sin(angle) * heading[:, 1]
    side = -np.sin(angle) * heading[:, 0] + np.cos(angle) * heading[:, 1]
    act = np.clip(np.column_stack((fwd, side, np.ones(len(pos)))) * 10.0, -1.0, 1.0)
    if base.config.embodiment == "unicycle":  # each robot turns towards the centre and drives there
        robots = base.robot_poses.reshape(-1, 3)
        to_centre = pos.mean(axis=0) - robots[:, :2]
        error = np.angle(np.exp(1j * (np.arctan2(to_centre[:, 1], to_centre[:, 0]) - robots[:, 2])))
        act = np.column_stack((np.clip(np.cos(error), 0, 1), np.clip(3 * error, -1, 1))).reshape(len(pos), 4)
    return dict(zip(base.possible_agents, act))


def random_actions(env, rng, n: int = 150) -> list[dict]:
    size = env.action_space(env.possible_agents[0]).shape
    return [{a: rng.uniform(-1, 1, size) for a in env.possible_agents} for _ in range(n)]


def trajectory(env, actions) -> np.ndarray:
    out = []
    for act in actions:
        obs, *_ = env.step(act)
        out.append(np.concatenate([env.unwrapped.poses.ravel(), np.concatenate(list(obs.values()))]))
    return np.array(out)


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_reset_after_history_equals_fresh_env(embodiment, topology):
    kwargs = dict(n_bars=10, embodiment=embodiment, topology=topology, spawn_size=3.0)
    used = barswarm_v0.parallel_env(**kwargs)
    used.reset(seed=1)
    contacts = 0
    for _ in range(120):  # a contact-heavy earlier episode
        *_, infos = used.step(inward_actions(used))
        contacts += sum(i["new_contacts"] for i in infos.values())
    assert contacts > 0, "the history must include contacts"
    used.reset(seed=7)
    fresh = barswarm_v0.parallel_env(**kwargs)
    fresh.reset(seed=7)
    actions = random_actions(fresh, np.random.default_rng(3), n=400)
    np.testing.assert_array_equal(trajectory(used, actions), trajectory(fresh, actions))


def test_reset_after_random_history_equals_fresh_env_at_30_bars():
    """The bar world's drift showed at N = 30 with the proximity graph (3 m within 500 steps before the fix)."""
    kwargs = dict(n_bars=30, topology="proximity")
    used = barswarm_v0.parallel_env(**kwargs)
    used.reset(seed=1)
    for act in random_actions(used, np.random.default_rng(1), n=50):
        used.step(act)
    used.reset(seed=7)
    fresh = barswarm_v0.parallel_env(**kwargs)
    fresh.reset(seed=7)
    actions = random_actions(fresh, np.random.default_rng(3), n=500)
    np.testing.assert_array_equal(trajectory(used, actions), trajectory(fresh, actions))


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_copy_of_env_with_history_continues_like_original(embodiment):
    env = barswarm_v0.parallel_env(n_bars=6, embodiment=embodiment, spawn_size=3.0)
    env.reset(seed=2)
    for _ in range(60):
        env.step(inward_actions(env))
    env.reset(seed=4)
    for _ in range(30):
        env.step(inward_actions(env))
    clones = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    actions = random_actions(env, np.random.default_rng(5))[:60]
    expected = trajectory(env, actions)
    for clone in clones:
        np.testing.assert_array_equal(trajectory(clone, actions), expected)


def test_rejected_reset_keeps_episode_rng_and_record():
    env = barswarm_v0.parallel_env(n_bars=4)
    twin = barswarm_v0.parallel_env(n_bars=4)
    for e in (env, twin):
        e.reset(seed=3)
        for _ in range(10):
            e.step(inward_actions(e))
    for bad in ({"poses": np.zeros((3, 3))}, {"poses": np.zeros((4, 3))}):
        with pytest.raises(ValueError, match="poses"):
            env.reset(seed=11, options=bad)
    with pytest.raises(ValueError):
        env.reset(seed=-1)
    np.testing.assert_array_equal(env.unwrapped.poses, twin.unwrapped.poses)
    # the running episode continues, and copies of it are still made and loaded
    actions = random_actions(env, np.random.default_rng(0))[:20]
    clone = pickle.loads(pickle.dumps(env))
    deep = copy.deepcopy(env)
    expected = trajectory(twin, actions)
    for e in (env, clone, deep):
        np.testing.assert_array_equal(trajectory(e, actions), expected)
    # the generator was not touched: the next unseeded reset matches the twin's
    obs, _ = env.reset()
    twin_obs, _ = twin.reset()
    for a in obs:
        np.testing.assert_array_equal(obs[a], twin_obs[a])


def test_reset_infos_have_the_step_info_keys():
    env = barswarm_v0.parallel_env(n_bars=3)
    _, reset_infos = env.reset(seed=0)
    *_, step_infos = env.step({a: np.zeros(3) for a in env.agents})
    assert set(reset_infos) == set(step_infos) == set(env.possible_agents)
    for a in env.possible_agents:
        assert reset_infos[a].keys() == step_infos[a].keys()
        assert reset_infos[a]["new_contacts"] == 0


@pytest.mark.parametrize(
    "call",
    [
        lambda e: e.step({a: np.zeros(3) for a in e.possible_agents}),
        lambda e: e.step_array(np.zeros((3, 3))),
        lambda e: e.render(),
        lambda e: e.state(),
        lambda e: e.swarm_metrics(),
        lambda e: e.poses,
        lambda e: e.distance_matrix,
        lambda e: e.touching,
    ],
)
def test_before_reset_says_call_reset_first(call):
    env = barswarm_v0.parallel_env(n_bars=3, render_mode="rgb_array")
    with pytest.raises(ResetNeeded, match=r"call reset\(\) first"):
        call(env)
    assert not hasattr(env, "poses")
    env.reset(seed=0)
    call(env)


def test_step_after_the_end_still_says_the_episode_ended():
    env = barswarm_v0.parallel_env(n_bars=3, max_cycles=1)
    env.reset(seed=0)
    env.step({a: np.zeros(3) for a in env.agents})
    with pytest.raises(ValueError, match="episode ended"):
        env.step({a: np.zeros(3) for a in env.possible_agents})


@pytest.mark.parametrize("topology", ["complete", "proximity"])
def test_metrics_are_a_pure_read(topology):
    """time_to_aggregate does not depend on how often swarm_metrics is asked; the oracle is the
    first-passage time of the diameter series computed from ``distance_matrix`` at every step."""
    kwargs = dict(n_bars=5, topology=topology, interaction_radius=3.0, spawn_size=3.0, max_cycles=200)
    often, rarely = barswarm_v0.parallel_env(**kwargs), barswarm_v0.parallel_env(**kwargs)
    obs_often, _ = often.reset(seed=9)
    obs_rarely, _ = rarely.reset(seed=9)
    policy = SwarmLawPolicy(often)
    diameters = [often.unwrapped.distance_matrix.max()]
    for _ in range(200):
        before = pickle.dumps(often)
        first = often.unwrapped.swarm_metrics()
        assert often.unwrapped.swarm_metrics() == first
        assert pickle.dumps(often) == before
        obs_often, *_ = often.step(policy(obs_often))
        obs_rarely, *_ = rarely.step(policy(obs_rarely))
        diameters.append(often.unwrapped.distance_matrix.max())
    m_often, m_rarely = often.unwrapped.swarm_metrics(), rarely.unwrapped.swarm_metrics()
    assert m_often == m_rarely
    dt = often.unwrapped.config.dt
    oracle = time_to_aggregate(np.arange(len(diameters)) * dt, diameters, often.unwrapped.config.aggregation_diameter)
    assert np.isfinite(oracle), "the expert should aggregate these five bars"
    assert m_often["time_to_aggregate"] == pytest.approx(oracle)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_diameter_bounds_agree_with_the_exact_diameter(backend):
    """Every branch of the O(N) bound test gives the exact answer (oracle: shapely's all-pairs maximum),
    in numpy (``metrics.diameter_exceeds``) and compiled (``NumbaBackend.diameter_exceeds``)."""
    import shapely

    from barswarm_env import kernels
    from barswarm_env.snapshot import NumbaBackend, NumpyBackend
    from tests.support.shapely_oracle import bar_segment

    if backend == "numba" and not kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    diameter_exceeds = (NumbaBackend if backend == "numba" else NumpyBackend).diameter_exceeds

    rng = np.random.default_rng(0)
    fallbacks = []
    for trial in range(200):
        n = int(rng.integers(2, 12))
        spread = rng.choice([0.2, 1.0, 3.0])
        poses = np.column_stack((rng.uniform(-spread, spread, (n, 2)), rng.uniform(-np.pi, np.pi, n)))
        h = rng.uniform(0.1, 0.5, n)
        segs = [bar_segment(p, hk) for p, hk in zip(poses, h)]
        exact = max(shapely.distance(a, b) for k, a in enumerate(segs) for b in segs[k + 1 :])
        for threshold in (exact * 0.5, exact - 1e-9, exact + 1e-9, exact * 2.0):
            widest = lambda e=exact: fallbacks.append(e) or e  # noqa: E731
            got = diameter_exceeds(poses[:, :2], poses[:, 2], h, threshold, None, widest)
            assert got == (exact > threshold), (trial, threshold, exact)
    # the bounds decide most cases themselves (the all-pairs fallback alone would pass the loop above)
    assert 0 < len(fallbacks) < 0.5 * 200 * 4
