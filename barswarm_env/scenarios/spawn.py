"""Initial conditions: the seeded spawn sampler and validation of user-given poses.

These are the default spawn and validation of every scenario (``base.Scenario``);
a scenario with static bodies also checks poses against them (``statics``).

Default spawn: midpoints uniform in a ``spawn_size`` square
centred on the origin, orientations uniform in (-pi/2, pi/2], accepted one bar
at a time when its segment distance to every bar already placed is at least
``spawn_gap``.

Connected spawn (``spawn_connected=True`` with ``topology="proximity"``): the
first bar as above; every next bar is drawn near a bar already placed, chosen
at random, and accepted when it is at least ``spawn_gap`` from every placed bar,
within ``interaction_radius`` of at least one, and its midpoint inside the
``spawn_size`` square. The proximity graph at reset is then connected (a tree
grown bar by bar, plus whatever other pairs happen to be close).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry import HALF_PI, bar_distance, wrap_angle
from ..graph import proximity_candidates

if TYPE_CHECKING:
    from ..config import BarSwarmConfig

#: Candidate poses drawn per bar before the sampler gives up.
SPAWN_ATTEMPTS = 2000
_BATCH = 64
#: Connected spawn: a link must be shorter than this fraction of interaction_radius, so that
#: rounding in the step's own distance computation (numpy or compiled) cannot drop the edge.
LINK_MARGIN = 1.0 - 1e-9


def first_clear_numpy(cand: np.ndarray, placed: np.ndarray, h_new: float, h_placed: np.ndarray, gap: float) -> int:
    """Index of the first candidate pose (B, 3) at segment distance >= ``gap`` from every placed bar, or -1."""
    d = bar_distance(cand[:, None, :], placed[None, :], h_new, h_placed[None, :])
    ok = np.nonzero(np.all(d >= gap, axis=1))[0]
    return int(ok[0]) if len(ok) else -1


def sample_poses(config: BarSwarmConfig, rng: np.random.Generator, first_clear=first_clear_numpy) -> np.ndarray:
    """Draw non-touching start poses (N, 3) with ``rng``.

    ``first_clear`` is the distance test (``first_clear_numpy`` or the backend's compiled
    one, ``kernels.first_clear``); both accept the same candidates, so the poses do not
    depend on it.
    """
    if config.spawn_connected and config.topology == "proximity":
        return sample_connected_poses(config, rng)
    half = 0.5 * config.spawn_size

    def draw(k: int) -> np.ndarray:
        return np.column_stack((rng.uniform(-half, half, (_BATCH, 2)), rng.uniform(-HALF_PI, HALF_PI, _BATCH)))

    where = f"inside spawn_size={config.spawn_size}"
    return place_one_by_one(config, draw, first_clear, where, "enlarge spawn_size or lower spawn_gap / n_bars")


def place_one_by_one(config: BarSwarmConfig, draw, first_clear, where: str, remedy: str) -> np.ndarray:
    """Poses (N, 3) placed bar by bar, orientations wrapped: ``draw(k)`` gives a batch of candidate
    poses for bar k (it may be empty), and the first at ``spawn_gap`` from every bar placed so far
    is kept; after ``SPAWN_ATTEMPTS`` candidates a ``ValueError`` says ``where`` it failed and ``remedy``."""
    n, h = config.n_bars, config.half_lengths
    poses = np.zeros((n, 3))
    for k in range(n):
        for _ in range(SPAWN_ATTEMPTS // _BATCH):
            cand = draw(k)
            if not len(cand):
                continue
            index = 0 if k == 0 else first_clear(cand, poses[:k], float(h[k]), h[:k], float(config.spawn_gap))
            if index >= 0:
                poses[k] = cand[index]
                break
        else:
            raise ValueError(
                f"could not place bar {k} of n_bars={n} with spawn_gap={config.spawn_gap} "
                f"{where} after {SPAWN_ATTEMPTS} tries: {remedy}"
            )
    poses[:, 2] = wrap_angle(poses[:, 2])
    return poses


def sample_connected_poses(config: BarSwarmConfig, rng: np.random.Generator) -> np.ndarray:
    """Draw non-touching start poses (N, 3) whose proximity graph is connected (see the module docstring)."""
    n, half = config.n_bars, 0.5 * config.spawn_size
    h, radius, gap = config.half_lengths, config.interaction_radius, config.spawn_gap
    poses = np.zeros((n, 3))
    poses[0] = (*rng.uniform(-half, half, 2), rng.uniform(-HALF_PI, HALF_PI))
    for k in range(1, n):
        for _ in range(SPAWN_ATTEMPTS // _BATCH):
            anchor = rng.integers(0, k, _BATCH)
            reach = radius + h[anchor] + h[k]  # a midpoint farther than this from the anchor's cannot link
            xy = poses[anchor, :2] + rng.uniform(-1.0, 1.0, (_BATCH, 2)) * reach[:, None]
            cand = np.column_stack((xy, rng.uniform(-HALF_PI, HALF_PI, _BATCH)))
            d = bar_distance(cand[:, None, :], poses[None, :k], float(h[k]), h[None, :k])
            ok = (
                np.all(np.abs(xy) <= half, axis=1)
                & np.all(d >= gap, axis=1)
                & np.any(d <= radius * LINK_MARGIN, axis=1)
            )
            hits = np.flatnonzero(ok)
            if len(hits):
                poses[k] = cand[hits[0]]
                break
        else:
            raise ValueError(
                f"spawn_connected: could not place bar {k} of n_bars={n} within interaction_radius={radius} "
                f"of a placed bar, spawn_gap={gap} from all, inside spawn_size={config.spawn_size}, "
                f"after {SPAWN_ATTEMPTS} tries: enlarge spawn_size or interaction_radius, or lower spawn_gap"
            )
    poses[:, 2] = wrap_angle(poses[:, 2])
    return poses


def validate_poses(poses, config: BarSwarmConfig) -> np.ndarray:
    """Check user poses for ``reset(options={"poses": ...})`` and return a float copy."""
    try:
        arr = np.array(poses, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"options['poses'] must be a numeric array of shape ({config.n_bars}, 3): {exc}") from None
    if arr.shape != (config.n_bars, 3):
        raise ValueError(
            f"options['poses'] has shape {arr.shape}: must be (n_bars, 3) = ({config.n_bars}, 3) of (x, y, theta)"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"options['poses'][{bad[0]}, {bad[1]}] = {arr[tuple(bad)]} is not finite")
    _check_bounds(arr, config)
    h = config.half_lengths
    clearance = 2 * config.bar_radius + config.start_margin
    # only pairs whose midpoints are near enough can be closer than the clearance: O(N) memory
    pairs = proximity_candidates(arr[:, :2], h, clearance)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    d = bar_distance(arr[pairs[:, 0]], arr[pairs[:, 1]], h[pairs[:, 0]], h[pairs[:, 1]])
    too_close = np.nonzero(d < clearance)[0]
    if len(too_close):
        i, j = pairs[too_close[0]]
        raise ValueError(
            f"options['poses']: bars {i} and {j} overlap or touch (segment distance {float(d[too_close[0]])!r} < "
            f"2 * bar_radius + start_margin = {clearance!r}); start poses must not touch: the physics "
            "counts a contact from segment distance 2 * bar_radius, and start_margin covers float rounding"
        )
    return arr


def _check_bounds(arr: np.ndarray, config: BarSwarmConfig) -> None:
    """Refuse coordinates where float64 cannot resolve a physics step or the contact test."""
    bound = config.max_position
    big = np.abs(arr[:, :2]) > bound
    if big.any():
        k, c = np.argwhere(big)[0]
        raise ValueError(
            f"options['poses'][{k}, {c}] = {float(arr[k, c])!r} is invalid: |x| and |y| must be at most "
            f"BarSwarmConfig.max_position = {bound:.6g} m (beyond it float64 cannot resolve a physics "
            "step or the contact test)"
        )
    angle_bound = bound / float(np.max(config.half_lengths))
    spun = np.abs(arr[:, 2]) > angle_bound
    if spun.any():
        k = int(np.argmax(spun))
        raise ValueError(
            f"options['poses'][{k}, 2] = {float(arr[k, 2])!r} is invalid: |theta| must be at most "
            f"max_position / max(half_length) = {angle_bound:.6g} rad (beyond it float64 cannot "
            "resolve the bar's ends)"
        )
