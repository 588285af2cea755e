"""Action inputs: what ``step``, ``step_array`` and the AEC env accept, refuse, clip and warn about.

Oracles: numpy's own dtype kinds (what a "real number" array is), ``np.clip`` (an
out-of-range action must act exactly like its clipped value), and counts of the
warnings and log records that the three entry points emit.
"""

from __future__ import annotations

import logging
import re
import warnings

import numpy as np
import pytest

from barswarm_env import ActionOutOfBoundsWarning, barswarm_v0
from barswarm_env.actions import action_array, agent_lookup, check_action, stack_actions

N = 3
BAD = {
    "str_array": np.array(["1", "0", "0"]),
    "str_list": ["0.5", "0", "0"],
    "bytes": np.array([b"1", b"0", b"0"]),
    "datetime64": np.array(["2020-01-01"] * 3, dtype="datetime64[D]"),
    "timedelta64": np.array([1, 0, 0], dtype="timedelta64[s]"),
    "complex": np.array([0.5 + 0.5j, 0, 0]),
    "complex_no_imag": np.array([0.5, 0, 0], dtype=complex),
    "bool": np.array([True, False, True]),
    "bool_list": [True, False, True],
    "object": np.array([0.1, 0.0, 0.0], dtype=object),
    "none": None,
    "masked": np.ma.masked_array([0.5, 0.0, 0.0], mask=[True, False, False]),
    "masked_nothing_masked": np.ma.masked_array([0.5, 0.0, 0.0]),
}
#: what the message must name besides the agent
BAD_PATTERN = {"masked": "masked", "masked_nothing_masked": "masked", "str_list": "<U3", "bool_list": "bool",
               "none": "object", "str_array": "<U1", "bytes": "S1", "datetime64": "datetime64",
               "timedelta64": "timedelta64", "complex": "complex", "complex_no_imag": "complex", "bool": "bool",
               "object": "object"}  # fmt: skip
GOOD = {
    "float64": np.array([0.5, -0.25, 0.75]),
    "float32": np.array([0.5, -0.25, 0.75], dtype=np.float32),
    "float16": np.array([0.5, -0.25, 0.75], dtype=np.float16),
    "int64": np.array([1, 0, -1]),
    "uint8": np.array([1, 0, 1], dtype=np.uint8),
    "int_list": [1, 0, -1],
    "float_list": [0.5, -0.25, 0.75],
}


def idle_dict(agents):
    return {a: np.zeros(3) for a in agents}


def aec_steps(env, actions_by_agent, cycles):
    """Run ``cycles`` AEC cycles giving each agent its action from the dict."""
    for _ in range(cycles * len(env.possible_agents)):
        agent = env.agent_selection
        *_, term, trunc, _ = env.last()
        env.step(None if term or trunc else actions_by_agent[agent])


# ------------------------------------------------------------------ item 8: refused dtypes
@pytest.mark.parametrize("name", list(BAD))
def test_step_dict_refuses_non_real_actions(name):
    env = barswarm_v0.parallel_env(n_bars=N)
    env.reset(seed=0)
    before = env.poses.copy()
    acts = dict(idle_dict(env.agents), bar_1=BAD[name])
    with pytest.raises(TypeError, match=rf"bar_1.*{BAD_PATTERN[name]}"):
        env.step(acts)
    assert np.array_equal(env.poses, before)  # nothing advanced
    ref = barswarm_v0.parallel_env(n_bars=N)
    ref.reset(seed=0)
    assert np.array_equal(env.step(idle_dict(env.agents))[0]["bar_1"], ref.step(idle_dict(ref.agents))[0]["bar_1"])


@pytest.mark.parametrize("name", list(BAD))
def test_step_array_refuses_non_real_actions(name):
    env = barswarm_v0.parallel_env(n_bars=N)
    env.reset(seed=0)
    before = env.poses.copy()
    rows = [np.zeros(3), BAD[name], np.zeros(3)]  # a list of rows: row 1 is bar_1's
    with pytest.raises(TypeError, match=rf"bar_1.*{BAD_PATTERN[name]}"):
        env.step_array(rows)
    if name not in ("str_list", "bool_list", "none"):  # a whole (N, 3) array of that dtype
        whole = np.ma.masked_array(np.zeros((N, 3)), mask=np.eye(N)) if "masked" in name else np.stack([BAD[name]] * N)
        with pytest.raises(TypeError, match=BAD_PATTERN[name]):
            env.step_array(whole)
    assert np.array_equal(env.poses, before)


@pytest.mark.parametrize("name", list(BAD))
def test_aec_refuses_non_real_actions_at_the_agents_own_turn(name):
    env = barswarm_v0.env(n_bars=N)
    env.reset(seed=0)
    env.step(np.zeros(3))  # bar_0
    assert env.agent_selection == "bar_1"
    with pytest.raises(TypeError, match=rf"bar_1.*{BAD_PATTERN[name]}"):
        env.step(BAD[name])
    assert env.agent_selection == "bar_1"  # the refused turn can be given again


@pytest.mark.parametrize("name", list(GOOD))
def test_real_number_actions_of_any_int_or_float_dtype_act_as_float64(name):
    value = GOOD[name]
    expected = np.asarray(value).astype(float)
    results = []
    for act in (value, expected):
        env = barswarm_v0.parallel_env(n_bars=N)
        env.reset(seed=3)
        env.step(dict(idle_dict(env.agents), bar_2=act))
        env.step_array([np.zeros(3), act, np.zeros(3)])
        results.append(env.poses)
    assert np.array_equal(*results)


def test_a_dict_of_plain_arrays_stacks_as_each_agents_own_check_does():
    """The dict step's one conversion of plain arrays against ``check_action`` agent by agent (the reference):
    mixed real dtypes give the same float64 rows in a new array; a shape or dtype that differs for one agent
    is refused naming that agent, as the per-agent path does."""
    agents = [f"bar_{k}" for k in range(N)]
    float32 = np.random.default_rng(0).uniform(-1, 1, (N, 3)).astype(np.float32)
    forms = {
        "float32 rows": list(float32),
        "mixed dtypes": [np.array([1, 0, -1]), np.array([0.5, -0.2, 0.7], np.float32), np.array([1, 2, 3], np.uint64)],
        "strided rows": list(np.arange(9.0).reshape(3, 3).T),  # columns of a C array: not contiguous
        "big-endian": list(float32.astype(">f4")),
        "read-only": [np.frombuffer(row.tobytes(), np.float32) for row in float32],
    }
    for name, rows in forms.items():
        want = np.array([check_action(a, v, 3) for a, v in zip(agents, rows)])
        for lookup in (None, agent_lookup(agents)):  # the env's step passes its kept lookup
            got = stack_actions(dict(zip(agents, rows)), agents, 3, lookup)
            assert got.dtype == np.float64 and got.flags.writeable and np.array_equal(got, want), name
            assert not any(np.shares_memory(got, v) for v in rows), name
    for bad, shape in ((np.zeros(4), r"\(4,\)"), (np.zeros((1, 3)), r"\(1, 3\)"), (np.array(0.5), r"\(\)")):
        with pytest.raises(ValueError, match=rf"action for bar_1 has shape {shape}: must be \(3,\)"):
            stack_actions(dict(zip(agents, [np.zeros(3), bad, np.zeros(3)])), agents, 3)
    with pytest.raises(ValueError, match=r"bar_0 has shape \(2,\)"):  # as many numbers in all as (3,) rows
        stack_actions(dict(zip(agents, [np.zeros(2), np.zeros(4), np.zeros(3)])), agents, 3)
    with pytest.raises(ValueError, match=r"bar_0 has shape \(3, 1\)"):  # every row of one other shape
        stack_actions(dict.fromkeys(agents, np.zeros((3, 1))), agents, 3)
    with pytest.raises(TypeError, match=r"bar_2.*bool"):  # stacking would promote the bool row to float
        stack_actions(dict(zip(agents, [np.zeros(3), np.zeros(3), np.array([True, False, True])])), agents, 3)


def test_agent_lookup_gives_each_agents_value_in_order_and_a_missing_agent_the_unkept_lookups_error():
    """``agent_lookup`` against a lookup per agent (one agent and several), and ``stack_actions`` given it: a dict
    without one agent, or with one unknown instead, raises what it raises without the lookup."""
    for agents in (["bar_0"], [f"bar_{k}" for k in range(N)]):
        actions = {a: np.full(3, 0.1 * k) for k, a in enumerate(reversed(agents))}  # insertion order reversed
        got = agent_lookup(agents)(actions)
        assert type(got) is tuple and len(got) == len(agents)
        assert all(v is actions[a] for v, a in zip(got, agents))
        with pytest.raises(KeyError):
            agent_lookup(agents)({"bar_9": np.zeros(3)})
    agents = [f"bar_{k}" for k in range(N)]
    for bad in ({**{a: np.zeros(3) for a in agents[:-1]}, "bar_9": np.zeros(3)}, {a: np.zeros(3) for a in agents[1:]}):
        errors = []
        for lookup in (None, agent_lookup(agents)):
            with pytest.raises(ValueError) as caught:
                stack_actions(bad, agents, 3, lookup)
            errors.append(str(caught.value))
        assert errors[0] == errors[1]


def test_an_array_of_actions_converts_as_each_agents_own_check_does():
    """``action_array`` (``step_array``'s conversion; plain arrays take a path of their own) against
    ``check_action`` row by row: plain arrays of every real dtype and layout give the same float64 rows in a new
    writable array; a bool array, a masked array and other shapes are refused as before."""
    agents = [f"bar_{k}" for k in range(N)]
    base = np.random.default_rng(1).uniform(-1.5, 1.5, (N, 3))
    forms = {
        "float64": base, "float32": base.astype(np.float32), "int": np.arange(9).reshape(3, 3) - 4,
        "uint8": np.arange(9, dtype=np.uint8).reshape(3, 3), "big-endian": base.astype(">f8"),
        "Fortran order": np.asfortranarray(base), "strided": np.arange(18.0).reshape(3, 6)[:, ::2],
        "read-only": np.frombuffer(base.tobytes()).reshape(3, 3), "list": base.tolist(),
    }  # fmt: skip
    for name, rows in forms.items():
        got = action_array(rows, agents, 3)
        want = np.array([check_action(a, v, 3) for a, v in zip(agents, rows)])
        assert got.dtype == np.float64 and got.flags.writeable and np.array_equal(got, want), name
        assert not (isinstance(rows, np.ndarray) and np.shares_memory(got, rows)), name
    for bad in (np.zeros((3, 2)), np.zeros((2, 3)), np.zeros((3, 3, 1))):
        shape = re.escape(str(bad.shape))
        with pytest.raises(ValueError, match=rf"actions have shape {shape}: must be \(3, 3\)"):
            action_array(bad, agents, 3)
    with pytest.raises(TypeError, match=r"bar_0.*bool"):
        action_array(np.ones((3, 3), dtype=bool), agents, 3)
    with pytest.raises(TypeError, match=r"masked array"):
        action_array(np.ma.masked_array(np.zeros((3, 3))), agents, 3)
    with pytest.raises(ValueError, match=r"after the episode ended"):
        action_array(np.zeros((0, 3)), [], 3)


def test_aec_keeps_each_turns_action_when_the_caller_reuses_one_buffer():
    buffer = np.zeros(3)
    env = barswarm_v0.env(n_bars=N)
    env.reset(seed=2)
    for k in range(N):
        buffer[:] = (0.1 * (k + 1), 0.0, 0.0)
        env.step(buffer)
    ref = barswarm_v0.parallel_env(n_bars=N)
    ref.reset(seed=2)
    ref.step({f"bar_{k}": np.array([0.1 * (k + 1), 0.0, 0.0]) for k in range(N)})
    assert np.array_equal(env.unwrapped.poses, ref.poses)


# ------------------------------------------------------------------ item 11: clip, warn once per episode
BIG = np.array([[5.0, -7.0, 3.0], [-2.0, 0.5, -9.0], [0.2, 1e6, -0.3]])
CYCLES = 6


def _count_clip_warnings(run):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run()
    return sum(issubclass(w.category, ActionOutOfBoundsWarning) for w in caught), caught


@pytest.mark.parametrize("form", ["step", "step_array", "aec"])
def test_out_of_range_actions_clip_like_np_clip_and_warn_once_per_episode(form, caplog):
    caplog.set_level(logging.DEBUG)

    def episodes(env, actions):
        poses = []
        for seed in (4, 5):
            env.reset(seed=seed)
            if form == "aec":
                aec_steps(env, dict(zip(env.possible_agents, actions)), CYCLES)
                poses.append(env.unwrapped.poses)
            else:
                for _ in range(CYCLES):
                    env.step(dict(zip(env.agents, actions))) if form == "step" else env.step_array(actions)
                poses.append(env.poses)
        return poses

    make = barswarm_v0.env if form == "aec" else barswarm_v0.parallel_env
    out_of_range = []
    count, caught = _count_clip_warnings(lambda: out_of_range.extend(episodes(make(n_bars=N), BIG)))
    assert count == 2  # two episodes, one warning each
    first = next(w for w in caught if issubclass(w.category, ActionOutOfBoundsWarning))
    assert "bar_0" in str(first.message) and "clipped" in str(first.message)
    assert not caplog.records  # no log lines (PettingZoo's clip wrapper logged one per action)
    clipped = []
    count, _ = _count_clip_warnings(lambda: clipped.extend(episodes(make(n_bars=N), np.clip(BIG, -1, 1))))
    assert count == 0
    assert not caplog.records
    for a, b in zip(out_of_range, clipped):
        assert np.array_equal(a, b)


def test_in_range_float64_and_float32_actions_give_no_warning_and_no_log_in_aec(caplog):
    caplog.set_level(logging.DEBUG)
    env = barswarm_v0.env(n_bars=N, max_cycles=CYCLES)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for dtype in (np.float64, np.float32):
            env.reset(seed=1)
            aec_steps(env, {a: np.array([0.5, -1.0, 1.0], dtype=dtype) for a in env.possible_agents}, CYCLES)
    assert not caplog.records


def test_warning_points_at_the_callers_line():
    env = barswarm_v0.parallel_env(n_bars=N)
    env.reset(seed=0)
    with pytest.warns(ActionOutOfBoundsWarning) as caught:
        env.step(dict(idle_dict(env.agents), bar_2=np.array([0.0, 2.0, 0.0])))
    assert caught[0].filename == __file__
    assert "bar_2" in str(caught[0].message)


def test_refused_step_does_not_use_up_the_episodes_warning():
    env = barswarm_v0.parallel_env(n_bars=N)
    env.reset(seed=0)
    bad = dict(idle_dict(env.agents), bar_0=np.array([2.0, 0.0, 0.0]), bar_1=np.array([np.nan, 0.0, 0.0]))
    count, _ = _count_clip_warnings(lambda: pytest.raises(ValueError, env.step, bad))
    assert count == 0  # the step is refused (NaN): nothing was clipped
    count, _ = _count_clip_warnings(lambda: env.step(dict(idle_dict(env.agents), bar_0=np.array([2.0, 0, 0]))))
    assert count == 1


def test_with_pythons_default_filter_the_warning_shows_once_for_many_episodes():
    env = barswarm_v0.parallel_env(n_bars=N, max_cycles=2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        for seed in range(4):
            env.reset(seed=seed)
            while env.agents:
                env.step(dict(zip(env.agents, BIG)))
    assert sum(issubclass(w.category, ActionOutOfBoundsWarning) for w in caught) == 1


def test_warning_turned_into_an_error_refuses_the_step_before_any_physics():
    env = barswarm_v0.parallel_env(n_bars=N)
    env.reset(seed=0)
    before = env.poses.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ActionOutOfBoundsWarning)
        with pytest.raises(ActionOutOfBoundsWarning, match="bar_0"):
            env.step_array(BIG)
    assert np.array_equal(env.poses, before)


@pytest.mark.parametrize("kind", [dict, "defaultdict"])
def test_step_dict_with_a_missing_or_unknown_agent_is_refused_and_the_callers_dict_is_left_alone(kind):
    """The key check: a plain dict and a subclass that answers every key (``defaultdict``) alike, each of
    missing, unknown and swapped keys refused by name, before any physics; the caller's dict not written."""
    from collections import defaultdict

    env = barswarm_v0.parallel_env(n_bars=N)
    env.reset(seed=0)
    agents = env.unwrapped.possible_agents

    def make(mapping):
        return dict(mapping) if kind is dict else defaultdict(lambda: np.zeros(3), mapping)

    cycle = env.unwrapped.swarm.cycle
    swapped = {**{a: np.zeros(3) for a in agents[:-1]}, "bar_99": np.zeros(3)}  # same count, one unknown
    for actions, pattern in (
        (make({a: np.zeros(3) for a in agents[:-1]}), "missing for agent"),
        (make({**idle_dict(agents), "bar_99": np.zeros(3)}), "unknown or finished"),
        (make(swapped), "unknown or finished"),
    ):
        keys = set(actions)
        with pytest.raises(ValueError, match=pattern):
            env.step(actions)
        assert set(actions) == keys and env.unwrapped.swarm.cycle == cycle
    env.step(make(idle_dict(agents)))
    assert env.unwrapped.swarm.cycle == cycle + 1
