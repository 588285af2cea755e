"""Swarm metrics computed from poses: Lyapunov J, cohesion, order, contacts.

``aggregation_metrics`` is the paper's task's entries of ``swarm_metrics()`` (what the base
``Scenario.metrics`` returns); the functions below it are their parts.

J is the paper's eq. 14 with the consensus sign corrected (docs/paper-departures.md, point 3):

    J = sum over edges [ a d_ij^2 / 2 + b / d_ij + k_c phi(theta_i - theta_j) ]

(``barrier="centreline"``, the default), or with ``barrier="clearance"`` the
barrier on the clearance g_ij = d_ij - 2 r (r: ``config.contact_radius``),

    J = sum over edges [ a d_ij^2 / 2 + B(g_ij) + k_c phi(theta_i - theta_j) ],
    B(g) = b / g for g >= g_0, continued along its tangent below g_0 = ``clearance_floor``,

which is infinite at contact of thick bars as b / d is for thin ones.
with phi(x) = 1 - cos(x) for consensus "paper", (1 - cos 2x) / 4 for
"nematic" (erratum 6) and 0 for "none". Orientations are the wrapped ones
(-pi/2, pi/2] that ``env.poses`` reports, as in the paper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .consensus import consensus_mode
from .geometry import segment_closest, unit

if TYPE_CHECKING:  # annotations only
    from .config import BarSwarmConfig


def aggregation_metrics(swarm) -> dict[str, float]:
    """The aggregation task's metrics of the swarm's current step (a ``swarm_view.SwarmView``, which imports
    this module through ``snapshot``: not annotated, so that no import loop exists even for type checkers).

    ``lyapunov_rate`` is nan after reset; ``time_to_aggregate`` is the first time from which
    the diameter has stayed at or below ``aggregation_diameter`` (inf while it is above).
    """
    cfg = swarm.config
    min_distance, diameter = swarm.pair_extremes()
    bound = cohesion_bound(cfg.n_bars, cfg)
    lyapunov, previous = swarm.lyapunov, swarm.previous_lyapunov
    rate = np.nan if previous is None else (lyapunov - previous) / cfg.dt
    edge_d, theta = swarm.edge_distances, swarm.theta
    return {
        "time": swarm.time,
        "lyapunov": lyapunov,
        "lyapunov_rate": float(rate),
        "diameter": diameter,
        "min_distance": min_distance,
        "mean_neighbor_distance": float(edge_d.mean()) if len(edge_d) else np.nan,
        "collisions": int(swarm.collisions),
        "static_collisions": int(swarm.static_collisions),
        "steps_in_contact": int(swarm.steps_in_contact),
        "in_contact": swarm.in_contact,
        "polar_order": polar_order(theta),
        "nematic_order": nematic_order(theta),
        "cohesion_bound": bound,
        "cohesion_holds": diameter <= bound,
        "time_to_aggregate": swarm.time_to_aggregate,
    }


def barrier_terms(d, repulsion: float, offset: float = 0.0, floor: float = 0.0):
    """(B, dB/dd) of the barrier on the gap g = d - offset: b / g, tangent-continued below ``floor``.

    ``offset = floor = 0`` is the paper's b / d exactly.
    """
    gap = np.asarray(d, dtype=float) - offset
    g = np.maximum(gap, floor) if floor > 0 else gap
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = -repulsion / (g * g)
        value = repulsion / g
        if floor > 0:  # tangent continuation below the floor
            value = value + slope * np.minimum(gap - floor, 0.0)
    return value, slope


def barrier_of(config: BarSwarmConfig) -> tuple[float, float]:
    """(offset, floor) of the config's barrier: (0, 0) for the paper's centreline barrier."""
    if config.barrier == "clearance":
        return config.barrier_offset, config.clearance_floor
    return 0.0, 0.0


def pair_potential(d, attraction: float, repulsion: float, offset: float = 0.0, floor: float = 0.0):
    """J1 of one pair: a d^2 / 2 + b / (d - offset) (infinite at contact of thin bars when offset = 0)."""
    d = np.asarray(d, dtype=float)
    return 0.5 * attraction * d * d + barrier_terms(d, repulsion, offset, floor)[0]


def pair_force(d, attraction: float, repulsion: float, offset: float = 0.0, floor: float = 0.0):
    """dJ1/dd = a d - b / (d - offset)^2: positive pulls the pair together."""
    d = np.asarray(d, dtype=float)
    return attraction * d + barrier_terms(d, repulsion, offset, floor)[1]


def rest_distance(config: BarSwarmConfig) -> float:
    """Distance at which a lone pair's force vanishes: (b/a)^(1/3), or the root d > offset of a d (d - offset)^2 = b."""
    a, b = config.attraction, config.repulsion
    offset, _ = barrier_of(config)
    if offset == 0.0:
        return (b / a) ** (1.0 / 3.0)
    roots = np.roots([a, -2.0 * a * offset, a * offset * offset, -b])  # a d (d - c)^2 - b, increasing for d > c
    return float(max(r.real for r in roots if abs(r.imag) < 1e-9 and r.real >= offset))


def edge_potential_floor(config: BarSwarmConfig) -> float:
    """Least value one edge's potential can take: the pair potential at ``rest_distance``.

    The pair potential is convex in d and the consensus term is >= 0, so J >= E * this over
    any configuration with E edges, whatever the policy: 1 - E * floor / J(0) bounds the
    J reduction an episode can reach.
    """
    return float(pair_potential(rest_distance(config), config.attraction, config.repulsion, *barrier_of(config)))


def consensus_potential(dtheta, gain: float, mode: str):
    """k_c phi(theta_i - theta_j) for the chosen consensus mode (``consensus.MODES``)."""
    return consensus_mode(mode).potential(np.asarray(dtheta, dtype=float), gain)


def consensus_torque(dtheta_ji, gain: float, mode: str):
    """-dphi/dtheta_i as a function of theta_j - theta_i: the consensus term of the law."""
    return consensus_mode(mode).torque(np.asarray(dtheta_ji, dtype=float), gain)


def edge_potential(d, dtheta, config: BarSwarmConfig):
    """Potential of each edge (J1 + J2 terms)."""
    return pair_potential(d, config.attraction, config.repulsion, *barrier_of(config)) + consensus_potential(
        dtheta, config.consensus_gain, config.consensus
    )


def agent_shares(n: int, edges: np.ndarray, edge_values: np.ndarray) -> np.ndarray:
    """Split each edge's value half to each end: shares sum to the total."""
    half = 0.5 * edge_values
    return np.bincount(edges[:, 0], half, minlength=n) + np.bincount(edges[:, 1], half, minlength=n)


def cohesion_bound(n: int, config: BarSwarmConfig) -> float:
    """Theorem 2's bound N (d* + 2h), with the longest bar's 2h and the rest distance d* (``rest_distance``)."""
    return n * (rest_distance(config) + 2.0 * float(np.max(config.half_lengths)))


def polar_order(theta) -> float:
    """|mean e^{j theta}|: 1 when all (wrapped) orientations agree."""
    return float(np.abs(np.mean(np.exp(1j * np.asarray(theta)))))


def nematic_order(theta) -> float:
    """|mean e^{2j theta}|: 1 when all bars are parallel, whatever their sign."""
    return float(np.abs(np.mean(np.exp(2j * np.asarray(theta)))))


def time_to_aggregate(times, diameters, threshold: float) -> float:
    """First of ``times`` from which the diameter stays at or below ``threshold``; inf if never."""
    times, diameters = np.asarray(times, dtype=float), np.asarray(diameters, dtype=float)
    if len(diameters) == 0:
        return float("inf")
    above = np.nonzero(diameters > threshold)[0]
    if len(above) == 0:
        return float(times[0])
    first = above[-1] + 1
    return float("inf") if first >= len(diameters) else float(times[first])


def diameter_exceeds(position, theta, half_lengths, threshold: float, edge_d, max_pair_distance) -> bool:
    """Whether the largest segment distance between two bars is above ``threshold``, exactly but cheaply.

    ``edge_d`` is the distance of every pair when the graph is complete (else None);
    ``max_pair_distance()`` returns the largest distance over every pair and is called only
    when the bounds cannot decide. Bounds, all O(N): every d_ij <= |p_i - p_j| <= 2 max_k
    |p_k - centroid|; and for the bar k farthest from the centroid, d_kj >= |p_k - p_j| - h_k
    - h_j, then its exact distances to every bar.
    """
    if edge_d is not None:
        return bool(len(edge_d) and edge_d.max() > threshold)
    offset = position - position.mean(axis=0)
    radius2 = np.einsum("ij,ij->i", offset, offset)  # squared, and einsum: cheap for small N
    k = int(np.argmax(radius2))
    if 4.0 * radius2[k] <= threshold * threshold:
        return False
    to_k = position - position[k]
    gap = np.sqrt(np.einsum("ij,ij->i", to_k, to_k)) - half_lengths - half_lengths[k]
    if gap.max() > threshold:
        return True
    u = unit(theta)
    d = segment_closest(position[k], u[k], half_lengths[k], position, u, half_lengths)[0]
    if d.max() > threshold:
        return True
    return bool(max_pair_distance() > threshold)
