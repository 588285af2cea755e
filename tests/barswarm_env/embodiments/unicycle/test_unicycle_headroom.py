"""The unicycle expert keeps speed for its endpoint feedback, so fast turns do not stretch the robots' spacing."""

import numpy as np

from barswarm_env import barswarm_v0
from barswarm_env.sizing import sized_kwargs
from baselines.swarm_law import ExpertSettings, SwarmLawPolicy
from baselines.unicycle import capped_feedforward, endpoint_velocities

#: Tuning seed (not a held-out one) on which the uncapped expert stretched a bar's robots by 1.8 % at t = 2.65 s.
STRETCH_SEED = 9311
STRETCH_STEPS = 80  # 4 s: the stretch peaks at 2.65 s and relaxes by 3.5 s
SPACING_LIMIT = 0.015


def test_cap_bounds_the_faster_end_and_keeps_direction():
    rng = np.random.default_rng(0)
    velocity = rng.normal(scale=3.0, size=(50, 3))
    h = rng.uniform(0.2, 0.6, size=50)
    ends = endpoint_velocities(velocity, h)
    capped = capped_feedforward(ends, 0.5)
    peak = np.linalg.norm(capped, axis=-1).max(axis=1)
    assert np.all(peak <= 0.5 + 1e-12)
    ratio = capped / ends  # one common factor per bar: the bar's motion (v, omega) keeps its direction
    assert np.allclose(ratio, ratio[:, :1, :1])
    slow = ends * (0.4 / np.linalg.norm(ends, axis=-1).max(axis=1))[:, None, None]
    assert np.array_equal(capped_feedforward(slow, 0.5), slow)  # commands within the cap pass unchanged


def _largest_spacing_error(settings: ExpertSettings) -> float:
    # STRETCH_SEED was chosen on pymunk's 10 solver iterations (iterations_per_layer=0); at N = 30 the
    # crowd-grown default is 21, under which the uncapped run of this seed stretches by 1.33 % only
    env = barswarm_v0.parallel_env(**{**sized_kwargs(30), "embodiment": "unicycle", "iterations_per_layer": 0.0})
    policy = SwarmLawPolicy(env, settings)
    obs, _ = env.reset(seed=STRETCH_SEED)
    two_h = 2.0 * env.unwrapped.config.half_lengths
    worst = 0.0
    for _ in range(STRETCH_STEPS):
        obs, *_ = env.step(policy(obs))
        c = env.unwrapped.robot_positions
        worst = max(worst, float(np.abs(np.linalg.norm(c[:, 1] - c[:, 0], axis=-1) / two_h - 1.0).max()))
    return worst


def test_fast_turn_keeps_the_spacing_within_the_paper_tolerance():
    assert _largest_spacing_error(ExpertSettings()) < SPACING_LIMIT
    # the same run without the cap stretches past it: the cap is what holds the spacing
    assert _largest_spacing_error(ExpertSettings(endpoint_speed_share=1e9)) > SPACING_LIMIT
