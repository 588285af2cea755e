"""Imperfect actuation (barswarm_env/actuation.py) against the perfect env driven by hand-made actions.

The oracle: a perfect env given the actions the model's definition says are carried out
(delayed, times 1 + gain noise, plus noise, slipped), with the noise drawn from a copy of
the env's generator in the documented order, must follow the same trajectory bit for bit.
"""

import copy
import warnings

import numpy as np
import pytest

from barswarm_env import ActionOutOfBoundsWarning, barswarm_v0, make_config

N, STEPS = 6, 15


def _pair(**fields):
    base = {"n_bars": N, **{k: v for k, v in fields.items() if k in ("embodiment", "scenario")}}
    imperfect = barswarm_v0.parallel_env(**{**base, **fields}).unwrapped
    perfect = barswarm_v0.parallel_env(**base).unwrapped
    imperfect.reset(seed=2)
    perfect.reset(seed=2)
    return imperfect, perfect


def _actions(env):
    return np.random.default_rng(9).uniform(-1.2, 1.2, (STEPS, N, env.action_space("bar_0").shape[0]))


def _step_both(imperfect, perfect, given, carried_out):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ActionOutOfBoundsWarning)
        imperfect.step_array(given)
        perfect.step_array(carried_out)
    np.testing.assert_array_equal(imperfect.state(), perfect.state())


@pytest.mark.parametrize("k", [1, 4])
def test_command_delay_is_exact(k):
    imperfect, perfect = _pair(command_delay=k)
    acts = _actions(imperfect)
    for t, a in enumerate(acts):
        _step_both(imperfect, perfect, a, acts[t - k] if t >= k else np.zeros_like(a))


def test_gain_and_additive_noise_follow_their_definition():
    gain, sigma = 0.2, 0.1
    imperfect, perfect = _pair(actuation_gain_noise=gain, actuation_noise=sigma)
    rng = copy.deepcopy(perfect.np_random)  # both generators stand after the spawn; the perfect one never moves
    for a in _actions(imperfect):
        e_gain = rng.standard_normal(a.shape)
        e_add = rng.standard_normal(a.shape)
        _step_both(imperfect, perfect, a, a * (1.0 + gain * e_gain) + sigma * e_add)
    assert imperfect.np_random.bit_generator.state == rng.bit_generator.state


def test_wheel_slip_scales_each_robot_by_one_factor_in_range():
    slip = 0.4
    imperfect, perfect = _pair(embodiment="unicycle", scenario="paper_simulation", wheel_slip=slip)
    rng = copy.deepcopy(perfect.np_random)
    for a in _actions(imperfect):
        s = rng.uniform(0.0, slip, (N, 2))  # one uniform per robot (A, B)
        kept = 1.0 - s
        _step_both(imperfect, perfect, a, a * np.repeat(kept, 2, axis=1))  # (q_A, w_A) by robot A's, (q_B, w_B) B's


def test_delay_then_noise_order():
    """The delay line holds the given actions; the noise acts when they are carried out."""
    sigma = 0.1
    imperfect, perfect = _pair(command_delay=2, actuation_noise=sigma)
    rng = copy.deepcopy(perfect.np_random)
    acts = _actions(imperfect)
    for t, a in enumerate(acts):
        late = acts[t - 2] if t >= 2 else np.zeros_like(a)
        _step_both(imperfect, perfect, a, late + sigma * rng.standard_normal(a.shape))


def test_non_finite_action_is_refused_before_the_delay_line():
    env = barswarm_v0.parallel_env(n_bars=N, command_delay=3).unwrapped
    env.reset(seed=0)
    before = copy.deepcopy(env.np_random.bit_generator.state)
    bad = np.zeros((N, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="bar_2"):
        env.step_array(bad)
    assert env.np_random.bit_generator.state == before
    for _ in range(4):  # the refused action never comes out of the line
        env.step_array(np.zeros((N, 3)))
    assert np.isfinite(env.state()).all()


def test_actuation_fields_are_validated():
    for name, bad in [
        ("actuation_gain_noise", -0.1),
        ("actuation_noise", float("inf")),
        ("command_delay", -2),
        ("wheel_slip", 1.5),
    ]:
        with pytest.raises(ValueError, match=name):
            make_config(**{name: bad})
    with pytest.raises(TypeError, match="command_delay"):
        make_config(command_delay=2.0)
    with pytest.raises(ValueError, match="wheel_slip=0.1 is invalid with embodiment='bar'"):
        make_config(wheel_slip=0.1)
