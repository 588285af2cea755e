"""Exact distance from a bar (a segment) to a disc, and its gradient in the bar's pose.

A bar has midpoint p, orientation theta, unit vector u = (cos, sin)(theta) and half
length h; a disc has centre c and radius rho. The segment's point closest to c is
q = p + t u with t = clip(u . (c - p), -h, h), and the distance is

    D = |c - q| - rho        (negative when the disc overlaps the centreline).

With n = (q - c) / |q - c| the unit vector from the centre to the closest point,

    dD/dp = n,    dD/dtheta = t (n . u_perp),    u_perp = (-sin, cos)(theta),

in both cases: where t is inside (-h, h), n is orthogonal to u and the change of t
does not move D; where t is clamped to an end, t is a constant and the end moves with
the bar. Where c lies on the centreline (|c - q| = 0) D is not differentiable and the
gradient returned is zero, as for ``geometry.bar_distance_grad`` at contact.

Everything broadcasts over leading dimensions (e.g. N bars against M discs with
``pose[:, None]`` and ``centre[None]``) and is plain vectorised numpy.
"""

from __future__ import annotations

import numpy as np


def _closest(pose, half_length, centre):
    pose, centre = np.asarray(pose, dtype=float), np.asarray(centre, dtype=float)
    u = np.stack((np.cos(pose[..., 2]), np.sin(pose[..., 2])), axis=-1)
    rel = centre - pose[..., :2]
    h = np.asarray(half_length, dtype=float)
    t = np.clip(np.sum(rel * u, axis=-1), -h, h)
    away = pose[..., :2] + t[..., None] * u - centre  # q - c
    return u, t, away


def segment_disc_distance(pose, half_length, centre, radius):
    """Distance (...) from bars at ``pose`` (..., 3) with ``half_length`` to discs at ``centre`` (..., 2)."""
    _, _, away = _closest(pose, half_length, centre)
    return np.linalg.norm(away, axis=-1) - np.asarray(radius, dtype=float)


def segment_disc_distance_grad(pose, half_length, centre, radius):
    """(distance (...), gradient (..., 3) in (x, y, theta)) of ``segment_disc_distance``."""
    u, t, away = _closest(pose, half_length, centre)
    gap = np.linalg.norm(away, axis=-1)
    safe = np.where(gap > 0.0, gap, 1.0)
    n = np.where((gap > 0.0)[..., None], away / safe[..., None], 0.0)
    u_perp = np.stack((-u[..., 1], u[..., 0]), axis=-1)
    d_theta = t * np.sum(n * u_perp, axis=-1)
    return gap - np.asarray(radius, dtype=float), np.concatenate((n, d_theta[..., None]), axis=-1)
