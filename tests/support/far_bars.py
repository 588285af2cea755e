"""Which bars lie beyond each bar's K nearest, from the env's own state: the oracle of the far-slot cues.

For ``training.far_slots_probe``'s cue and the set policy's far pool (``--set-near-slots``): each bar's
neighbours ordered by segment distance (the env's pair distances over every pair, ties by index, as the
env orders its slots), and for the bars after the first K their midpoints in the bar's frame and their
wrapped orientations' differences, read from the world's poses rather than from the observation.
"""

from __future__ import annotations

import numpy as np


def far_bars(env, keep: int):
    """Per bar i, ``(far indices, their midpoints in bar i's frame (F, 2), theta_j - theta_i (F,))``."""
    base = env.unwrapped
    n, state, theta = base.config.n_bars, base._swarm.state, base._swarm.snap.theta
    pairs, d = base._view.pair_distances()
    dist = np.full((n, n), np.inf)
    dist[pairs[:, 0], pairs[:, 1]] = dist[pairs[:, 1], pairs[:, 0]] = d
    out = []
    for i in range(n):
        order = sorted((j for j in range(n) if j != i), key=lambda j: (dist[i, j], j))
        far = np.array(order[keep:], dtype=int)
        c, s = np.cos(state[i, 2]), np.sin(state[i, 2])
        rel = state[far, :2] - state[i, :2]
        body = np.stack((c * rel[:, 0] + s * rel[:, 1], c * rel[:, 1] - s * rel[:, 0]), axis=1)
        out.append((far, body, theta[far] - theta[i]))
    return out
