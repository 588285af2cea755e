"""The expert's actions equal those recorded from its implementation before the vectorised rewrite.

``tests/data/expert_actions.npz`` (``tests/data/record_expert_actions.py``) holds observations of
bar, unicycle and orchard rollouts with the actions the expert took on them before issue 25. The
expert now runs on them again and must give the same actions to floating-point tolerance (``ATOL``):
the numpy path (``BARSWARM_BACKEND=numpy``) and the compiled law's exact mode (``law_kernel``, ``exact=True``:
the reference's library calls) on every state and bar; the compiled default (the same law without library
calls per slot, equal to rounding) on every state and bar too, except at a bar whose recorded Armijo
decision was a rounding-level tie: its |slack| within the rounding margin that the frozen reference
``tests/support/expert_reference.py`` computes from the recorded state (which it must reproduce). There the
action must be the one the other decision gives, to the same tolerance, and such ties must be rare
(``MAX_OTHER_SHARE`` of the bar states resolved the other way). A law with a mutated gain fails the check.
Each bar's action depends on its own observation row only (decentralised): perturbing one row
changes that bar's action and no other.
"""

from __future__ import annotations

import functools
import json
import os
from unittest import mock

import numpy as np
import pytest

from barswarm_env import barswarm_v0, kernels
from baselines.law_kernel import expert_velocities
from baselines.policies import make_policy
from baselines.swarm_law import carry_out, neighbourhood
from tests.data import record_expert_actions as record
from tests.support.expert_reference import candidate_factors, guarded, reference_step

DATA = np.load(record.OUT)
CASES = json.loads(DATA["cases"].tobytes().decode())
BACKENDS = [
    "numpy",
    pytest.param("numba", marks=pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")),
]
needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
#: Absolute tolerance on every action component (actions are O(1); the paths differ by about 1e-14).
ATOL = 1e-9
#: At most this share of the bar states may be resolved on the other side of an Armijo tie than recorded ...
MAX_OTHER_SHARE = 0.01
#: ... and at most this share may be ties (the recorded decision within the reference's rounding margin):
#: the recording's states at rest (measured: 9.2 % of 6128 bar states at ``MARGIN_ULPS`` 16).
MAX_TIE_SHARE = 0.1
#: The cases the bar law's kernel drives (the orchard expert uses its law-only mode, which is exact).
LAW_CASES = sorted(name for name in record.CASES if not name.startswith("orchard"))


def _policy(name, backend, monkeypatch):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env, policy = record.make_case(name)
    assert policy.compiled == (backend == "numba")
    return env, policy


def _exact_actions(policy, obs):
    """The compiled law in its exact mode (the numpy reference's library calls), as actions."""
    velocity = expert_velocities(obs, policy._law_kernel_args, exact=True)
    return carry_out(velocity, obs, policy.layout, policy.config, policy.settings)


def check_up_to_ties(policy, states, recorded, got) -> tuple[int, int]:
    """Assert ``got`` (S, N, A) equals ``recorded`` within ``ATOL`` except at Armijo ties, where it must be an
    admissible decision's action; returns (tie bar states, bar states resolved the other way)."""
    ties = other = 0
    factors = candidate_factors(policy)
    for obs, want, have in zip(states, recorded, got):
        obs = np.asarray(obs, dtype=float)
        ref = reference_step(obs, policy)
        layout, config, settings = policy.layout, policy.config, policy.settings
        # the oracle is the recorded implementation: it reproduces the recorded actions
        np.testing.assert_allclose(carry_out(guarded(ref, ref.scale, policy), obs, layout, config, settings),
                                   want, rtol=0, atol=ATOL)  # fmt: skip
        tie = ref.options.sum(axis=1) > 1
        ties += int(tie.sum())
        same = np.all(np.abs(have - want) <= ATOL, axis=-1)
        for b in np.flatnonzero(~same):
            assert tie[b], f"bar {b}: action {have[b]} != recorded {want[b]} and its Armijo decision is no tie"
            alternatives = [
                carry_out(guarded(ref, np.full(len(obs), f), policy), obs, layout, config, settings)[b]
                for f, ok in zip(factors, ref.options[b]) if ok
            ]  # fmt: skip
            assert any(np.all(np.abs(have[b] - a) <= ATOL) for a in alternatives), (
                f"bar {b}: action {have[b]} is neither the recorded {want[b]} nor a tie's other outcome"
            )
            other += 1
    return ties, other


def test_recording_covers_the_issue_cases():
    assert set(CASES) == set(record.CASES)
    assert {"bar_n3_complete_clearance", "bar_n30_complete_clearance", "bar_n10_proximity_centreline"} <= set(CASES)
    assert any(n.startswith("unicycle") for n in CASES) and any(n.startswith("orchard_transit") for n in CASES)
    assert record.OUT.stat().st_size < 2e6


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(record.CASES))
def test_actions_equal_recorded(name, backend, monkeypatch):
    """Every state and bar to ``ATOL``: the numpy path everywhere, the compiled one on the orchard cases (its
    law-only mode is exact); the compiled bar law: ``test_compiled_law_equals_recorded_up_to_ties``."""
    env, policy = _policy(name, backend, monkeypatch)
    obs, expected = DATA[f"{name}/obs"], DATA[f"{name}/actions"]
    got = np.stack([record.expert_actions(policy, o) for o in obs])
    if backend == "numpy" or name not in LAW_CASES:
        np.testing.assert_allclose(got, expected, rtol=0, atol=ATOL)
    # the dict API gives the same actions, as float32, per agent
    agents = env.possible_agents[: obs.shape[1]]
    out = policy(dict(zip(agents, obs[-1])))
    assert list(out) == agents and all(a.dtype == np.float32 for a in out.values())
    np.testing.assert_array_equal(np.stack(list(out.values())), got[-1].astype(np.float32))
    env.close()


@needs_numba
@pytest.mark.parametrize("name", LAW_CASES)
def test_compiled_exact_mode_equals_recorded(name, monkeypatch):
    env, policy = _policy(name, "numba", monkeypatch)
    obs, expected = DATA[f"{name}/obs"], DATA[f"{name}/actions"]
    got = np.stack([_exact_actions(policy, np.asarray(o, dtype=float)) for o in obs])
    np.testing.assert_allclose(got, expected, rtol=0, atol=ATOL)
    env.close()


@functools.cache
def _compiled_against_recorded(name) -> tuple[int, int, int]:
    """``check_up_to_ties`` of the compiled default on case ``name``: (ties, resolved the other way, bar states)."""
    with mock.patch.dict(os.environ, {"BARSWARM_BACKEND": "numba"}):
        env, policy = record.make_case(name)
    assert policy.compiled
    obs, expected = DATA[f"{name}/obs"], DATA[f"{name}/actions"]
    got = np.stack([record.expert_actions(policy, o) for o in obs])
    env.close()
    return (*check_up_to_ties(policy, obs, expected, got), expected.shape[0] * expected.shape[1])


@needs_numba
@pytest.mark.parametrize("name", LAW_CASES)
def test_compiled_law_equals_recorded_up_to_ties(name):
    ties, other, _ = _compiled_against_recorded(name)
    assert other <= ties


@needs_numba
def test_ties_are_rare_and_few_are_resolved_the_other_way():
    """Over all bar-law cases: the compiled default leaves at most ``MAX_OTHER_SHARE`` of the bar states on the
    other side of a tie, and ties (``MAX_TIE_SHARE``) come from the recording's states at rest, where a bar's
    velocity is so small that its held step leaves the local potential unchanged to rounding (11 of 6128 bar
    states were resolved the other way when the check was written; a kernel closer to the reference may
    resolve none)."""
    ties, other, states = np.sum([_compiled_against_recorded(name) for name in LAW_CASES], axis=0)
    assert other <= MAX_OTHER_SHARE * states, (other, states)
    assert ties <= MAX_TIE_SHARE * states, (ties, states)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("field", ["attraction", "consensus_gain"])
def test_a_mutated_gain_fails_the_check(field, backend, monkeypatch):
    """The tie-aware check is a real oracle: the law with one gain 1 % off does not pass it."""
    name = "bar_n10_complete_clearance"
    env, policy = _policy(name, backend, monkeypatch)
    obs, expected = DATA[f"{name}/obs"], DATA[f"{name}/actions"]
    spec, policy_name, _ = record.CASES[name]
    kwargs = {**record.env_kwargs(spec), field: 1.01 * getattr(policy.config, field)}
    wrong_env = barswarm_v0.parallel_env(**kwargs)
    wrong = make_policy(policy_name, wrong_env, seed=0)
    assert wrong.compiled == policy.compiled
    got = np.stack([record.expert_actions(wrong, o) for o in obs])
    with pytest.raises(AssertionError):
        check_up_to_ties(policy, obs, expected, got)
    env.close()
    wrong_env.close()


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


@needs_numba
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
