"""Interaction topologies: which bars see each other (the paper's graph G).

Edges are returned as an ``(E, 2)`` int array of pairs ``i < j`` (each
undirected edge once, sorted); ``adjacency`` and ``laplacian`` turn them into
the paper's matrices A and L = D - A.

- ``complete``: every pair (the paper's runs).
- ``ring``: i ~ i + 1 (mod N), by agent index.
- ``random``: connected random graph, drawn once per episode from the env's
  seeded generator: a random spanning tree plus every other pair with
  probability ``edge_probability``.
- ``proximity``: pairs whose segment distance is at most ``interaction_radius``,
  recomputed every step (the paper's "time-varying interactions" future work).
"""

from __future__ import annotations

import numpy as np

from .config import BarSwarmConfig


def complete_edges(n: int) -> np.ndarray:
    i, j = np.triu_indices(n, k=1)
    return np.stack((i, j), axis=1)


def ring_edges(n: int) -> np.ndarray:
    i = np.arange(n)
    pairs = np.sort(np.stack((i, (i + 1) % n), axis=1), axis=1)
    return np.unique(pairs, axis=0)


def random_connected_edges(n: int, probability: float, rng: np.random.Generator) -> np.ndarray:
    order = rng.permutation(n)
    parents = order[rng.integers(0, np.arange(1, n))]  # attach order[k] to an earlier node
    tree = np.stack((parents, order[1:]), axis=1)
    pairs = complete_edges(n)
    extra = pairs[rng.random(len(pairs)) < probability]
    return np.unique(np.sort(np.concatenate((tree, extra)), axis=1), axis=0)


def proximity_candidates(midpoints: np.ndarray, half_lengths: np.ndarray, radius: float) -> np.ndarray:
    """Pairs that may lie within ``radius``: segment distance >= |p_i - p_j| - h_i - h_j."""
    pairs = complete_edges(len(midpoints))
    i, j = pairs.T
    gap = np.linalg.norm(midpoints[i] - midpoints[j], axis=1) - half_lengths[i] - half_lengths[j]
    return pairs[gap <= radius]


def adjacency(n: int, edges: np.ndarray) -> np.ndarray:
    a = np.zeros((n, n), dtype=np.int8)
    a[edges[:, 0], edges[:, 1]] = 1
    a[edges[:, 1], edges[:, 0]] = 1
    return a


def laplacian(adj: np.ndarray) -> np.ndarray:
    adj = np.asarray(adj, dtype=float)
    return np.diag(adj.sum(axis=1)) - adj


def edges_from_adjacency(adj: np.ndarray) -> np.ndarray:
    i, j = np.nonzero(np.triu(np.asarray(adj), k=1))
    return np.stack((i, j), axis=1)


def static_edges(config: BarSwarmConfig, rng: np.random.Generator) -> np.ndarray | None:
    """Edges of the episode for fixed topologies; None for ``proximity``."""
    n = config.n_bars
    if config.topology == "complete":
        return complete_edges(n)
    if config.topology == "ring":
        return ring_edges(n)
    if config.topology == "random":
        return random_connected_edges(n, config.edge_probability, rng)
    return None
