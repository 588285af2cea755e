"""The read-only ``SwarmView`` handed to scenarios, and the scenario's ownership of the task.

Oracles: shapely for segment distances, J's telescoping (the shares sum to J) for the
paper's reward, hand-computed terms for a test-only scenario with its own observation
block, reward and metric (the example of docs/extending-scenarios.md).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from barswarm_env import ResetNeeded, barswarm_v0
from barswarm_env.scenarios import Scenario, register, unregister
from tests.support.shapely_oracle import bar_segment

ARRAYS = ("state", "position", "body_angle", "theta", "velocity", "edges", "edge_distances", "shares",
          "previous_shares", "new_contacts", "new_static_contacts", "failed", "half_lengths")  # fmt: skip


def _stepped(steps=5, **kwargs):
    env = barswarm_v0.parallel_env(**kwargs)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    return env


@pytest.mark.parametrize("name", ARRAYS)
def test_the_view_arrays_cannot_be_written(name):
    env = _stepped()
    array = getattr(env.unwrapped.swarm, name)
    before = array.copy()
    with pytest.raises(ValueError, match="read-only"):
        array[...] = 0
    np.testing.assert_array_equal(getattr(env.unwrapped.swarm, name), before)


@pytest.mark.parametrize("topology", ["complete", "proximity"])
def test_the_view_agrees_with_shapely_and_the_env(topology):
    env = _stepped(n_bars=6, spawn_size=3.0, topology=topology)
    base = env.unwrapped
    swarm = base.swarm
    h = base.config.half_lengths
    segments = [bar_segment(p, hk) for p, hk in zip(swarm.poses, h)]
    d = {(i, j): segments[i].distance(segments[j]) for i, j in itertools.combinations(range(6), 2)}
    lo, hi = swarm.pair_extremes()
    assert lo == pytest.approx(min(d.values()), abs=1e-9) and hi == pytest.approx(max(d.values()), abs=1e-9)
    for (i, j), dij in d.items():
        assert swarm.distance_matrix[i, j] == pytest.approx(dij, abs=1e-9)
    for (i, j), dij in zip(swarm.edges, swarm.edge_distances):
        assert dij == pytest.approx(d[(i, j)], abs=1e-9)
    np.testing.assert_array_equal(swarm.poses, base.poses)
    np.testing.assert_array_equal(swarm.velocity, base.velocities)
    np.testing.assert_array_equal(swarm.adjacency, base.adjacency)
    assert swarm.cycle == 5 and swarm.time == pytest.approx(5 * base.config.dt)
    assert swarm.shares.sum() == pytest.approx(swarm.lyapunov, rel=1e-12)


def test_the_default_reward_is_the_drop_of_the_share_of_j_minus_the_contact_penalty():
    """Summed over agents, the reward is the drop of J minus the penalty twice per contact (both agents pay)."""
    env = barswarm_v0.parallel_env(n_bars=4, collision_penalty=0.75, reward_scale=2.0)
    env.reset(options={"poses": [[0.0, 0.0, 0.0], [0.8, 0.0, 0.0], [0.0, 2.0, 0.0], [0.8, 2.0, 0.0]]})
    swarm, contacts = env.unwrapped.swarm, 0
    for k in range(120):  # pairs pushed head on into each other, then pulled apart, in turn
        j_before = swarm.lyapunov
        push = 1.0 if (k // 15) % 2 == 0 else -1.0
        act = {a: np.array([push * (1 if i % 2 == 0 else -1), 0.0, 0.0], dtype=np.float32)
               for i, a in enumerate(env.agents)}  # fmt: skip
        _, rewards, _, _, infos = env.step(act)
        expected = 2.0 * (j_before - swarm.lyapunov) - 0.75 * 2 * swarm.contact_events
        assert sum(rewards.values()) == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert sum(i["new_contacts"] for i in infos.values()) == 2 * swarm.contact_events
        contacts += swarm.contact_events
    assert contacts > 0  # the penalty was exercised
    assert env.unwrapped.swarm_metrics()["collisions"] == contacts


def test_contact_counters_are_the_worlds_record_step_by_step():
    """Oracle: the world's own contact record read after every step (the agent pairs that came into contact, the
    pairs touching now): the episode's collisions and steps in contact, the step's events and each agent's new
    contacts (both agents of each new pair) counted from it by hand."""
    env = barswarm_v0.parallel_env(n_bars=4)
    env.reset(options={"poses": [[0.0, 0.0, 0.0], [0.8, 0.0, 0.0], [0.0, 2.0, 0.0], [0.8, 2.0, 0.0]]})
    base, swarm = env.unwrapped, env.unwrapped.swarm
    collisions = in_contact = held = 0
    for k in range(120):  # pairs pushed head on into each other, then pulled apart, in turn
        push = 1.0 if (k // 15) % 2 == 0 else -1.0
        act = np.array([[push * (1 if i % 2 == 0 else -1), 0.0, 0.0] for i in range(4)])
        _, _, new_contacts, _ = base.step_array(act)
        pairs, touching = list(base._world.step_events), bool(base._world.touching)
        collisions += len(pairs)
        in_contact += bool(pairs) or touching
        held += touching and not pairs
        expected = np.zeros(4, dtype=np.int64)
        for i, j in pairs:
            expected[i] += 1
            expected[j] += 1
        assert swarm.contact_events == len(pairs)
        np.testing.assert_array_equal(new_contacts, expected)
        np.testing.assert_array_equal(swarm.new_contacts, expected)
    m = base.swarm_metrics()
    assert collisions > 0 and held > 0  # steps with new contacts and steps with contacts held from before
    assert (m["collisions"], m["steps_in_contact"]) == (collisions, in_contact)


class Homing(Scenario):
    """The aggregation task, plus a pull towards the origin (docs/extending-scenarios.md)."""

    preset = {"n_bars": 6}
    observation_fields = {"home_distance": 1}

    def begin_episode(self, statics, poses):
        super().begin_episode(statics, poses)
        self.distance = None

    def update(self, swarm):
        self.previous, self.distance = self.distance, np.hypot(*swarm.position.T)

    def observation_block(self, swarm):
        return self.distance[:, None]

    def reward(self, swarm):
        return super().reward(swarm) + 0.1 * (self.previous - self.distance)

    def metrics(self, swarm):
        return {**super().metrics(swarm), "mean_home_distance": float(self.distance.mean())}


@pytest.fixture
def homing():
    register("homing", Homing)
    yield "homing"
    unregister("homing")


def test_a_scenario_owns_its_observation_block_reward_and_metrics(homing):
    homed = barswarm_v0.parallel_env(scenario=homing)
    plain = barswarm_v0.parallel_env(scenario="random", n_bars=6)
    obs_h, _ = homed.reset(seed=4)
    obs_p, _ = plain.reset(seed=4)
    part = homed.unwrapped.scenario_slices["home_distance"]
    assert part == slice(plain.unwrapped.obs_layout.size, plain.unwrapped.obs_layout.size + 1)
    rng = np.random.default_rng(1)
    for _ in range(10):
        before = np.hypot(*homed.unwrapped.poses[:, :2].T)
        act = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in homed.agents}
        obs_h, r_h, *_ = homed.step(act)
        obs_p, r_p, *_ = plain.step(act)
        after = np.hypot(*homed.unwrapped.poses[:, :2].T)
        for k, a in enumerate(homed.agents):
            np.testing.assert_array_equal(obs_h[a][: part.start], obs_p[a])  # the same swarm underneath
            assert obs_h[a][part][0] == pytest.approx(after[k], rel=1e-6)
            assert r_h[a] - r_p[a] == pytest.approx(0.1 * (before[k] - after[k]), abs=1e-12)
    metrics = homed.unwrapped.swarm_metrics()
    assert metrics["mean_home_distance"] == pytest.approx(after.mean(), rel=1e-12)
    plain_metrics = plain.unwrapped.swarm_metrics()
    assert {k: metrics[k] for k in plain_metrics} == plain_metrics


def test_the_view_is_kept_across_resets():
    env = _stepped(steps=3)
    swarm = env.unwrapped.swarm
    env.reset(seed=9)
    assert env.unwrapped.swarm is swarm
    assert swarm.cycle == 0 and swarm.previous_shares is None and swarm.collisions == 0
    np.testing.assert_array_equal(swarm.poses, env.unwrapped.poses)


def test_the_view_needs_a_reset():
    env = barswarm_v0.parallel_env()
    with pytest.raises(ResetNeeded, match="swarm needs an episode"):
        _ = env.unwrapped.swarm
