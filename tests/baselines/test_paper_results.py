"""The paper's results reproduced with the expert (Theorems 1-2, section V), over 20 seeds per preset.

J tolerance: the law is continuous-time gradient descent, but the env holds each
command for dt = 0.05 s and bars track it through bounded-force actuators, so J
is only non-increasing up to time stepping. The expert's step-size control keeps
every step's relative increase below JITTER (measured: below 3e-4). Steps in which
a wrapped orientation crosses +-pi/2 are excluded with the paper's consensus:
there J2 itself jumps (docs/paper-departures.md, point 5), whatever the policy does.
"""

import numpy as np
import pytest

from barswarm_env import barswarm_v0
from baselines.evaluation.episode import run_episode
from baselines.policies import make_policy

SEEDS = range(20)
JITTER = 1e-3
MIN_J_REDUCTION = 0.8
MIN_POLAR_ORDER = 0.95


def _rollouts(scenario, policy_name="expert", seeds=SEEDS, **kwargs):
    env = barswarm_v0.parallel_env(scenario=scenario, **kwargs)
    return env.unwrapped.config, [run_episode(env, make_policy(policy_name, env, s), s) for s in seeds]


@pytest.fixture(scope="module", params=["paper_simulation", "paper_experiment"])
def expert_runs(request):
    return _rollouts(request.param)


def test_presets_match_the_paper(expert_runs):
    config, _ = expert_runs
    assert 2 * config.half_length == pytest.approx(0.665)
    assert config.n_bars == {"paper_simulation": 10, "paper_experiment": 3}[config.scenario]


def test_no_contact_at_any_step(expert_runs):
    _, records = expert_runs
    assert [r.summary["collisions"] for r in records] == [0] * len(records)
    assert [r.summary["steps_in_contact"] for r in records] == [0] * len(records)
    config, _ = expert_runs
    assert min(r.summary["min_distance"] for r in records) > 2 * config.bar_radius


def test_lyapunov_non_increasing_up_to_jitter(expert_runs):
    _, records = expert_runs
    worst = max(r.summary["j_max_increase"] for r in records)
    assert worst <= JITTER


def test_lyapunov_falls_by_80_percent(expert_runs):
    _, records = expert_runs
    assert min(r.summary["j_reduction"] for r in records) >= MIN_J_REDUCTION


def test_final_diameter_within_theorem_2_bound(expert_runs):
    config, records = expert_runs
    bound = config.n_bars * ((config.repulsion / config.attraction) ** (1 / 3) + 2 * config.half_length)
    assert max(r.summary["final_diameter"] for r in records) <= bound
    for r in records:  # the bound holds for every pair at the end
        assert r.distance_to_first[-1].max() <= bound


def test_bars_align_with_paper_consensus(expert_runs):
    _, records = expert_runs
    assert min(r.summary["final_polar_order"] for r in records) >= MIN_POLAR_ORDER


def test_printed_sign_does_not_align():
    """docs/paper-departures.md, point 3: the consensus sign as printed drives bars apart in angle."""
    _, records = _rollouts("paper_simulation", "printed_law", seeds=range(5))
    polar = np.array([r.summary["final_polar_order"] for r in records])
    assert polar.mean() < 0.6
    assert polar.max() < MIN_POLAR_ORDER


def test_segment_distance_beats_point_mass_law():
    """The midpoint-distance law of ref. [26] lets bars collide; the segment law does not."""
    _, point = _rollouts("paper_simulation", "point_mass", seeds=range(3))
    assert all(r.summary["collisions"] > 0 for r in point)
