"""The orchard's extra potential terms: a barrier on each bar-to-trunk clearance and a goal attraction.

Both are shared by the orchard scenarios' reward (``scenarios/orchard.py``) and the orchard
expert (``baselines/orchard_expert.py``), so the expert descends the potential the reward pays.

Trunk barrier, on the clearance g = D - contact_radius between a bar's body and a trunk
(D the exact segment-to-disc distance, ``disc_distance``), vanishing with its slope at the
sensing reach G = trunk_sensing_radius - contact_radius:

    phi(g) = b_t (1/g + g/G^2 - 2/G)   for floor <= g < G,   0 for g >= G,

continued along its tangent below ``floor`` (``clearance_floor``) so that it stays finite
(and C^1) at contact. phi'(g) = b_t (1/G^2 - 1/g^2) <= 0.

Goal attraction on a bar's midpoint p, with r = p - goal, a pseudo-Huber distance in which
the offset across the rows (y) weighs w times more than along them, so that the swarm lines
up with the goal's corridor in the headland before it enters the rows (the pull is at most
k_g w, so it does not swamp the barriers far from the goal):

    psi(r) = k_g (sqrt(r_x^2 + w^2 r_y^2 + delta^2) - delta),
    grad psi = k_g (r_x, w^2 r_y) / sqrt(r_x^2 + w^2 r_y^2 + delta^2).
"""

from __future__ import annotations

import numpy as np


def trunk_barrier(g, gain: float, reach: float, floor: float):
    """(phi(g), phi'(g)) elementwise for clearances ``g`` (inf or NaN-free; inf gives 0, 0)."""
    g = np.asarray(g, dtype=float)
    if reach <= floor:
        raise ValueError(f"trunk barrier reach {reach!r} must exceed clearance_floor {floor!r}")
    gc = np.clip(g, floor, reach)
    value = gain * (1.0 / gc + gc / reach**2 - 2.0 / reach)
    slope = gain * (1.0 / reach**2 - 1.0 / gc**2)
    value = value + slope * (np.minimum(g, floor) - floor)  # the tangent below the floor (0 above it)
    far = g >= reach
    return np.where(far, 0.0, value), np.where(far, 0.0, slope)


def goal_potential(rel, gain: float, smoothing: float, lateral: float = 1.0):
    """(psi (...), gradient (..., 2)) for midpoint-minus-goal vectors ``rel`` (..., 2), world axes.

    ``lateral`` is w, the weight of the y offset; in a bar's frame rotate ``rel`` back first.
    """
    rel = np.asarray(rel, dtype=float)
    weighted = rel * np.array([1.0, lateral])
    root = np.sqrt(np.sum(weighted * weighted, axis=-1) + smoothing**2)
    return gain * (root - smoothing), gain * weighted * np.array([1.0, lateral]) / root[..., None]
