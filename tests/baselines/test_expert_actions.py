"""The expert's actions equal those recorded from its implementation before the vectorised rewrite.

``tests/data/expert_actions.npz`` (``tests/data/record_expert_actions.py``) holds observations of
bar, unicycle and orchard rollouts with the actions the expert took on them before issue 25. The
expert now runs on them again, on the compiled path (``baselines.law_kernel``) and on the numpy
one (``BARSWARM_BACKEND=numpy``), and must give the same actions to floating-point tolerance.
Each bar's action depends on its own observation row only (decentralised): perturbing one row
changes that bar's action and no other.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from barswarm_env import kernels
from baselines.swarm_law import neighbourhood
from tests.data import record_expert_actions as record

DATA = np.load(record.OUT)
CASES = json.loads(DATA["cases"].tobytes().decode())
BACKENDS = [
    "numpy",
    pytest.param("numba", marks=pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")),
]
ATOL = 1e-9


def _policy(name, backend, monkeypatch):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env, policy = record.make_case(name)
    assert policy.compiled == (backend == "numba")
    return env, policy


def test_recording_covers_the_issue_cases():
    assert set(CASES) == set(record.CASES)
    assert {"bar_n3_complete_clearance", "bar_n30_complete_clearance", "bar_n10_proximity_centreline"} <= set(CASES)
    assert any(n.startswith("unicycle") for n in CASES) and any(n.startswith("orchard_transit") for n in CASES)
    assert record.OUT.stat().st_size < 2e6


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(record.CASES))
def test_actions_equal_recorded(name, backend, monkeypatch):
    env, policy = _policy(name, backend, monkeypatch)
    obs, expected = DATA[f"{name}/obs"], DATA[f"{name}/actions"]
    got = np.stack([record.expert_actions(policy, o) for o in obs])
    np.testing.assert_allclose(got, expected, rtol=0, atol=ATOL)
    # the dict API gives the same actions, as float32, per agent
    agents = env.possible_agents[: obs.shape[1]]
    out = policy(dict(zip(agents, obs[-1])))
    assert list(out) == agents and all(a.dtype == np.float32 for a in out.values())
    np.testing.assert_array_equal(np.stack(list(out.values())), expected[-1].astype(np.float32))
    env.close()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["bar_n10_dense_clearance", "unicycle_n10_complete_centreline"])
def test_each_action_depends_on_its_own_row_only(name, backend, monkeypatch):
    env, policy = _policy(name, backend, monkeypatch)
    obs = DATA[f"{name}/obs"][-1].copy()
    before = record.expert_actions(policy, obs)
    nb = policy.layout.neighbor_block(obs)  # a view: writing it perturbs obs
    k = 3
    nb[k, :, :2] += np.float32(0.05)  # bar k sees every neighbour shifted
    obs[k, policy.layout.own_half_length] *= np.float32(1.1)
    after = record.expert_actions(policy, obs)
    others = np.arange(len(obs)) != k
    np.testing.assert_array_equal(after[others], before[others])
    assert not np.allclose(after[k], before[k], rtol=0, atol=1e-6)
    env.close()


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("name", ["orchard_aggregate_n10_proximity", "orchard_transit_n10_bar"])
def test_orchard_compiled_step_scale_is_the_numpy_one(name, monkeypatch):
    """Random commands (many rejected steps) on recorded orchard observations: the compiled Armijo
    control (``baselines.orchard_kernel``) picks the numpy reference's factor for every bar."""
    env, policy = _policy(name, "numba", monkeypatch)
    rng = np.random.default_rng(0)
    rejected = 0
    for obs in DATA[f"{name}/obs"]:
        obs = np.asarray(obs, dtype=float)
        nbh = neighbourhood(obs, policy.layout)
        trunks, goal = policy.trunk_view(obs), policy.goal_offset(obs)
        velocity = rng.normal(0.0, 0.3, (len(obs), 3))
        args = (nbh, velocity, nbh.h_i[..., 0], *trunks, goal)
        fast = policy.step_scale(*args)
        policy.compiled = False
        np.testing.assert_array_equal(fast, policy.step_scale(*args))
        policy.compiled = True
        rejected += int(np.sum(fast < 1.0))
    assert rejected > 50  # the comparison covers the smaller candidates and the zero factor
    env.close()
