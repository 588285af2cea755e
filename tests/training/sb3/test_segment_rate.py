"""The gate's segment distance and its gradient (training.sb3.segment_rate) against shapely.

Oracles: shapely's distance between the two centrelines, and its central finite differences in
the own bar's pose (x, y, theta about its midpoint, in its own frame); on a real observation the
env's own segment ``distance`` field.
"""

import numpy as np
import pytest

from tests.support.optional import require

torch = require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from barswarm_env.observations import NEIGHBOR  # noqa: E402
from tests.support.shapely_oracle import bar_segment  # noqa: E402
from training.sb3.segment_rate import segment_distance_and_rate  # noqa: E402

STEP = 1e-6  # finite-difference step in m and rad


def _shapely_distance(own_pose, h_i, rel, phi, h_j):
    return bar_segment(np.asarray(own_pose, float), h_i).distance(bar_segment(np.array([*rel, phi]), h_j))


def _finite_differences(h_i, rel, phi, h_j):
    """(central differences (3,), whether the one-sided differences agree: no kink within the step)."""
    d0 = _shapely_distance((0, 0, 0), h_i, rel, phi, h_j)
    central, smooth = np.empty(3), True
    for k in range(3):
        step = np.zeros(3)
        step[k] = STEP
        up, down = _shapely_distance(step, h_i, rel, phi, h_j), _shapely_distance(-step, h_i, rel, phi, h_j)
        central[k] = (up - down) / (2 * STEP)
        smooth &= abs((up - d0) - (d0 - down)) < 1e-10
    return d0, central, smooth


def _ours(h_i, rel, phi, h_j):
    d, rate = segment_distance_and_rate(
        torch.tensor(np.asarray(rel, dtype=np.float64)[None]),
        torch.tensor([[np.sin(phi), np.cos(phi)]], dtype=torch.float64),
        torch.tensor([[h_j]], dtype=torch.float64),
        torch.tensor([[h_i]], dtype=torch.float64),
    )
    return d.item(), rate.numpy()[0]


def test_distance_and_rate_match_shapely_and_its_finite_differences_on_random_poses():
    rng = np.random.default_rng(5000)
    kinks = 0
    for _ in range(400):
        h_i, h_j = rng.uniform(0.05, 0.5, 2)
        rel, phi = rng.uniform(-1.2, 1.2, 2), rng.uniform(-np.pi, np.pi)
        d0, central, smooth = _finite_differences(h_i, rel, phi, h_j)
        d, rate = _ours(h_i, rel, phi, h_j)
        assert d == pytest.approx(d0, abs=1e-12)
        if not smooth:
            kinks += 1
            continue
        np.testing.assert_allclose(rate, central, atol=1e-6)
    assert kinks < 20  # a kink within a micrometre of a random pose is rare


@pytest.mark.parametrize(
    "h_i, rel, phi, h_j",
    [
        (0.3, (0.2, 0.1), 0.0, 0.3),  # parallel, the projections overlap on [-0.1, 0.3]
        (0.3, (-0.25, -0.15), np.pi, 0.2),  # parallel, antiparallel direction, overlap on [-0.3, -0.05]
        (0.4, (0.05, 0.2), 0.0, 0.1),  # parallel, the neighbour's projection inside the own bar
        (0.1, (0.02, -0.3), 0.0, 0.4),  # parallel, the own bar's projection inside the neighbour's
        (0.3, (0.9, 0.0), 0.0, 0.3),  # collinear, end facing end
        (0.3, (0.8, 0.2), 0.0, 0.3),  # parallel, no overlap: end facing end
        (0.3, (0.0, 0.5), np.pi / 2, 0.2),  # perpendicular, end facing the middle
    ],
)
def test_parallel_and_end_facing_cases_give_the_central_difference(h_i, rel, phi, h_j):
    d0, central, _ = _finite_differences(h_i, rel, phi, h_j)
    d, rate = _ours(h_i, rel, phi, h_j)
    assert d == pytest.approx(d0, abs=1e-12)
    np.testing.assert_allclose(rate, central, atol=1e-6)


@pytest.mark.parametrize(
    "h_i, rel, phi, h_j",
    [(0.3, (0.1, 0.05), 1.0, 0.3), (0.3, (0.0, 0.0), np.pi / 2, 0.1), (0.2, (-0.15, 0.02), -0.4, 0.5)],
)
def test_crossing_centrelines_are_at_distance_zero_with_rate_zero(h_i, rel, phi, h_j):
    d0, central, smooth = _finite_differences(h_i, rel, phi, h_j)
    assert d0 == 0 and smooth and not central.any()
    d, rate = _ours(h_i, rel, phi, h_j)
    assert d == 0 and not rate.any()


def test_on_real_observations_the_distance_is_the_envs_and_slots_broadcast():
    env = barswarm_v0.parallel_env(n_bars=8, max_cycles=30)
    obs, _ = env.reset(seed=5001)
    layout = env.unwrapped.obs_layout
    stacked = np.stack([obs[a] for a in env.possible_agents])
    slots = torch.as_tensor(layout.neighbor_block(stacked))  # (8, 7, slot size), float32
    own_half = torch.as_tensor(stacked[:, layout.own_half_length])[:, None, :]
    d, rate = segment_distance_and_rate(
        slots[..., NEIGHBOR.rel_position],
        slots[..., NEIGHBOR.rel_orientation],
        slots[..., NEIGHBOR.half_length],
        own_half,
    )
    assert d.shape == (8, 7, 1) and rate.shape == (8, 7, 3)
    np.testing.assert_allclose(d.numpy(), slots[..., NEIGHBOR.distance].numpy(), atol=1e-5)
    # the translation part of the rate is a unit vector (minus the normal) wherever the bars are apart
    np.testing.assert_allclose(np.linalg.norm(rate[..., :2].numpy(), axis=-1), 1.0, atol=1e-5)
