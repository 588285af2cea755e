"""Robustness: copies continue identically, runs repeat across processes, long runs stay sane, no tunnelling.

Soak tests come in two sizes: a reduced one that runs in CI, and the full one under
the ``slow`` marker (``python -m pytest -m slow``): 100,000 random-action steps and
the expert over 200 seeds at N = 3, 10, 30.
"""

import copy
import hashlib
import math
import pickle
import subprocess
import sys

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from baselines.policies import make_policy
from tests.support.hang import HANG_TIMEOUT  # noqa: E402


def _actions(env, rng, steps):
    size = env.action_space(env.possible_agents[0]).shape[0]
    return [{a: rng.uniform(-1, 1, size).astype(np.float32) for a in env.possible_agents} for _ in range(steps)]


def _continue(env, plan):
    out = []
    for act in plan:
        obs, rewards, *_ = env.step(act)
        out.append((np.stack(list(obs.values())), np.array(list(rewards.values()))))
    return out


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_bars": 8, "spawn_size": 2.0},  # crowded: contacts in flight when copied
        {"n_bars": 6, "embodiment": "unicycle", "spawn_size": 2.0},
        {"n_bars": 12, "topology": "proximity", "interaction_radius": 0.8},
        {"n_bars": 5, "topology": "random", "reward": "global"},
    ],
)
def test_copies_mid_episode_continue_identically(kwargs):
    env = barswarm_v0.parallel_env(max_cycles=400, **kwargs)
    env.reset(seed=3)
    plan = _actions(env, np.random.default_rng(1), 300)
    for act in plan[:150]:
        env.step(act)
    deep, pickled = copy.deepcopy(env), pickle.loads(pickle.dumps(env))
    assert deep.unwrapped.swarm_metrics()["collisions"] == env.unwrapped.swarm_metrics()["collisions"]
    reference = _continue(env, plan[150:])
    for clone in (deep, pickled):
        got = _continue(clone, plan[150:])
        for (o1, r1), (o2, r2) in zip(reference, got):
            assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
        assert np.array_equal(clone.unwrapped.poses, env.unwrapped.poses)


def test_aec_env_pickles_mid_episode():
    aec = barswarm_v0.env(n_bars=4, max_cycles=50)
    aec.reset(seed=0)
    for k, agent in enumerate(aec.agent_iter()):
        if k == 40:
            break
        aec.step(aec.action_space(agent).sample())
    clone = pickle.loads(pickle.dumps(aec))
    np.testing.assert_array_equal(clone.unwrapped.poses, aec.unwrapped.poses)


TRAJECTORY_SCRIPT = """
import hashlib, sys, numpy as np
from barswarm_env import barswarm_v0
env = barswarm_v0.parallel_env(n_bars=10, spawn_size=3.0, embodiment=sys.argv[1])
obs, _ = env.reset(seed=7)
rng = np.random.default_rng(7)
size = env.action_space("bar_0").shape[0]
h = hashlib.sha256()
while env.agents:
    obs, rewards, *_ = env.step({a: rng.uniform(-1, 1, size).astype(np.float32) for a in env.agents})
    h.update(env.unwrapped.poses.tobytes()); h.update(np.array(list(rewards.values())).tobytes())
print(h.hexdigest())
"""


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_bit_identical_across_processes(embodiment):
    cmd = [sys.executable, "-c", TRAJECTORY_SCRIPT, embodiment]
    runs = [subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_TIMEOUT) for _ in range(2)]
    digests = [r.stdout.strip() for r in runs]
    assert all(r.returncode == 0 for r in runs), runs[0].stderr
    assert digests[0] == digests[1] and len(digests[0]) == 64


def _soak(total_steps):
    configs = [
        {"n_bars": 3},
        {"n_bars": 10, "topology": "ring", "max_speed": 1.0, "substeps": 10},
        {"n_bars": 30, "topology": "proximity"},
        {"n_bars": 12, "topology": "random", "half_length": 0.5, "bar_radius": 0.05},
        {"n_bars": 6, "embodiment": "unicycle"},
    ]
    per_config = total_steps // len(configs)
    for k, kwargs in enumerate(configs):
        env = barswarm_v0.parallel_env(max_cycles=500, **kwargs)
        space = env.observation_space("bar_0")
        rng = np.random.default_rng(k)
        size = env.action_space("bar_0").shape[0]
        steps, seed = 0, 0
        reach = 0.5 * env.unwrapped.config.spawn_size
        while steps < per_config:
            obs, _ = env.reset(seed=seed)
            seed += 1
            while env.agents and steps < per_config:
                obs, rewards, *_ = env.step({a: rng.uniform(-1, 1, size).astype(np.float32) for a in env.agents})
                steps += 1
                stacked = np.stack(list(obs.values()))
                assert np.isfinite(stacked).all() and all(space.contains(o) for o in obs.values())
                assert np.isfinite(list(rewards.values())).all()
                poses = env.unwrapped.poses
                # random walk: at most max_speed * t away from the spawn square, never to infinity
                assert np.abs(poses[:, :2]).max() <= reach + env.unwrapped.config.max_speed * 500 * 0.05 + 1.0


def test_soak_random_actions_reduced():
    _soak(10_000)


@pytest.mark.slow
def test_soak_random_actions_full():
    _soak(100_000)


def _expert_contacts(n_bars, seeds):
    env = barswarm_v0.parallel_env(n_bars=n_bars)
    total = 0
    for seed in seeds:
        policy = make_policy("expert", env)
        obs, _ = env.reset(seed=seed)
        while env.agents:
            obs, *_ = env.step(policy(obs))
        total += env.unwrapped.swarm_metrics()["collisions"]
    return total


@pytest.mark.parametrize("n_bars", [3, 10, 30])
def test_expert_never_touches_reduced(n_bars):
    assert _expert_contacts(n_bars, range(500, 506)) == 0


@pytest.mark.slow
@pytest.mark.parametrize("n_bars", [3, 10, 30])
def test_expert_never_touches_200_seeds(n_bars):
    assert _expert_contacts(n_bars, range(200)) == 0


@pytest.mark.parametrize("layout", ["end_to_end", "side_by_side", "crossing_t", "diagonal"])
def test_no_tunnelling_at_the_fastest_legal_setting(layout):
    """Two bars driven at each other at full speed with the fewest substeps the rule allows."""
    max_speed, r, fraction, translation = 6.0, 0.02, 0.75, 0.36  # max_step_travel, max_step_translation
    substeps = max(
        math.ceil((math.sqrt(2) * max_speed + 1.5 * 0.3325) * 0.05 / (fraction * r)),
        math.ceil(math.sqrt(2) * max_speed * 0.05 / (translation * r)),
    )
    env = barswarm_v0.parallel_env(n_bars=2, max_speed=max_speed, substeps=substeps, max_cycles=40)
    poses, drive = {
        "end_to_end": ([[-0.5, 0, 0], [0.5, 0, 0]], ([1, 0, 0], [-1, 0, 0])),
        "side_by_side": ([[0, -0.4, 0], [0, 0.4, 0]], ([0, 1, 0], [0, -1, 0])),
        "crossing_t": ([[0, -0.6, 0], [0, 0.2, np.pi / 2]], ([0, 1, 0], [-1, 0, 0])),
        # diagonal commands (forward and sideways both saturated) are the fastest: sqrt(2) * max_speed
        "diagonal": ([[0, -0.4, np.pi / 4], [0, 0.4, np.pi / 4]], ([1, 1, 0], [-1, -1, 0])),
    }[layout]
    env.reset(options={"poses": poses})
    # the order of the midpoints along the contact normal must never flip
    axis = {"end_to_end": (1.0, 0.0), "diagonal": (-np.sqrt(0.5), np.sqrt(0.5))}.get(layout, (0.0, 1.0))
    axis = np.array(axis)
    order = np.sign((np.array(poses[1])[:2] - np.array(poses[0])[:2]) @ axis)
    for _ in range(30):
        env.step({"bar_0": np.array(drive[0], np.float32), "bar_1": np.array(drive[1], np.float32)})
        p = env.unwrapped.poses
        tangent = np.array([axis[1], -axis[0]])
        if layout == "diagonal" and abs((p[1, :2] - p[0, :2]) @ tangent) >= 2 * 0.3325:
            continue  # parallel bars that slid past each other's ends went round, not through
        assert np.sign((p[1, :2] - p[0, :2]) @ axis) == order, "the bars passed through each other"
        assert env.unwrapped.swarm_metrics()["min_distance"] > 0.5 * r
    assert env.unwrapped.swarm_metrics()["collisions"] >= 1
    with pytest.raises(ValueError, match="substeps"):
        barswarm_v0.parallel_env(n_bars=2, max_speed=max_speed, substeps=substeps - 1)


def test_type_errors_name_the_culprit():
    env = barswarm_v0.parallel_env(n_bars=3)
    env.reset(seed=0)
    acts = {a: np.zeros(3, np.float32) for a in env.agents}
    with pytest.raises(TypeError, match="bar_1 must be numeric"):
        env.step(dict(acts, bar_1=np.array(["a", "b", "c"])))
    with pytest.raises(TypeError, match="actions must be a dict"):
        env.step([np.zeros(3)] * 3)
    with pytest.raises(TypeError, match="options must be a dict"):
        env.reset(options=[("poses", None)])
    with pytest.raises(TypeError, match=r"options\['poses'\] must be a numeric array"):
        env.reset(options={"poses": [["a", "b", "c"]] * 3})
    # nothing above lost the episode
    obs, *_ = env.step(acts)
    assert set(obs) == set(env.possible_agents)


def test_hash_helper_is_stable():
    # guards the cross-process test: hashing the same arrays twice gives the same digest
    arr = np.arange(6.0)
    assert hashlib.sha256(arr.tobytes()).hexdigest() == hashlib.sha256(arr.copy().tobytes()).hexdigest()
