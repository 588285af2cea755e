"""Exact bar-to-bar (segment-to-segment) distance, closest points and gradient.

A bar i has midpoint p_i, orientation theta_i and half length h_i; its ends are
A_i = p_i - h_i u_i and B_i = p_i + h_i u_i with u_i = (cos, sin)(theta_i)
(paper eq. 7). A point of the bar is A_i + t (B_i - A_i), t in [0, 1].

The paper's Lemma 1 (clamp both line parameters independently, eq. 4) is wrong
(docs/paper-departures.md, point 1) and is not used. In 2-D the exact rule is: if the
segments cross, d = 0; otherwise d is the least of the four endpoint-to-segment
distances. Parallel, colinear and identical bars need no special case.

The gradient (paper eqs. 9-12) is evaluated at the exact closest points, with
alpha = h_i (2t - 1) and beta = h_j (1 - 2u) (erratum 2). Where d = 0 the
distance is not differentiable and the gradient returned is zero.

Everything broadcasts over leading dimensions and is plain vectorised numpy.
"""

from __future__ import annotations

import numpy as np

from .ends_distance import PairPlan, bar_ends, ends_distance
from .numpy_calls import clip, count_nonzero

HALF_PI = 0.5 * np.pi


def wrap_angle(theta):
    """Wrap an orientation to the paper's range (-pi/2, pi/2] (a bar has no front)."""
    theta = np.asarray(theta, dtype=float)
    wrapped = np.mod(theta + HALF_PI, np.pi) - HALF_PI
    return np.where(wrapped == -HALF_PI, HALF_PI, wrapped)


#: ``wrap_angles``' constants as 0-d arrays: the same floats, and an array operand is the cheaper call.
_HALF_PI, _PI, _MINUS_HALF_PI = np.array(HALF_PI), np.array(np.pi), np.array(-HALF_PI)


def wrap_angles(theta: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``wrap_angle``'s values of a float64 array, as a new array (or into ``out``), in fewer numpy calls (the
    step's hot path)."""
    wrapped = np.add(theta, _HALF_PI, out=out)
    np.mod(wrapped, _PI, out=wrapped)
    np.subtract(wrapped, _HALF_PI, out=wrapped)
    low = np.equal(wrapped, _MINUS_HALF_PI)
    if count_nonzero(low):
        wrapped[low] = HALF_PI
    return wrapped


def unit(theta):
    """(cos, sin)(theta) stacked on a new last axis."""
    theta = np.asarray(theta, dtype=float)
    return np.stack((np.cos(theta), np.sin(theta)), axis=-1)


def perp(v):
    """Rotate 2-vectors on the last axis by +90 degrees."""
    return np.stack((-v[..., 1], v[..., 0]), axis=-1)


def _pair_dots(dix, diy, djx, djy, rx, ry):
    """The dot products of two bars' directions d_i, d_j and the vector r = A_i - A_j, component-wise.

    ``(d_i.d_i, d_j.d_j, d_i.d_j, r.d_i, r.d_j, r.r)``, each summed first term first, as einsum sums
    two terms (the numpy closest-point functions share it, so their floats agree bit for bit).
    """
    return (
        dix * dix + diy * diy,
        djx * djx + djy * djy,
        dix * djx + diy * djy,
        rx * dix + ry * diy,
        rx * djx + ry * djy,
        rx * rx + ry * ry,
    )


def segment_closest(p_i, u_i, h_i, p_j, u_j, h_j):
    """Closest points of bars (p_i, u_i, h_i) and (p_j, u_j, h_j).

    ``p`` and ``u`` are ``[..., 2]``, ``h`` broadcasts against ``[...]``.
    Returns ``(d, t, u, w)``: the distance, the closest-point parameters on bar i
    and bar j (0 at end A, 1 at end B) and ``w = c_i - c_j`` (``[..., 2]``).
    """
    h_i = np.asarray(h_i, dtype=float)[..., None]
    h_j = np.asarray(h_j, dtype=float)[..., None]
    d_i = 2.0 * h_i * u_i
    d_j = 2.0 * h_j * u_j
    r = (p_i - h_i * u_i) - (p_j - h_j * u_j)  # A_i - A_j
    # the dot products on the last axis, as einsum sums two terms: first times first plus second times second
    dix, diy, djx, djy, rx, ry = d_i[..., 0], d_i[..., 1], d_j[..., 0], d_j[..., 1], r[..., 0], r[..., 1]
    l_ii, l_jj, l_ij, r_i, r_j, r_r = _pair_dots(dix, diy, djx, djy, rx, ry)

    # Four endpoint-to-segment candidates: an end of i (t = 0, 1) projected onto j, and an end of j
    # (u = 0, 1) projected onto i; the first of the least squared distances wins (as argmin picks).
    t_2, t_3 = clip(-r_i / l_ii, 0.0, 1.0), clip((l_ij - r_i) / l_ii, 0.0, 1.0)
    u_0, u_1 = clip(r_j / l_jj, 0.0, 1.0), clip((r_j + l_ij) / l_jj, 0.0, 1.0)
    best = _sq(r_r, l_ii, l_jj, l_ij, r_i, r_j, 0.0, u_0)
    t, u = np.zeros(best.shape), u_0
    for t_c, u_c in ((1.0, u_1), (t_2, 0.0), (t_3, 1.0)):
        sq = _sq(r_r, l_ii, l_jj, l_ij, r_i, r_j, t_c, u_c)
        better = sq < best
        best, t, u = np.where(better, sq, best), np.where(better, t_c, t), np.where(better, u_c, u)

    # Crossing bars (orientation test: each segment's ends lie strictly on both
    # sides of the other's line): d = 0 at the crossing point. Touching without
    # crossing is already d = 0 through the candidates above.
    o_1 = -(dix * ry - diy * rx)  # A_j relative to A_i
    o_2 = dix * (djy - ry) - diy * (djx - rx)  # B_j relative to A_i
    o_3 = djx * ry - djy * rx  # A_i relative to A_j
    o_4 = djx * (ry + diy) - djy * (rx + dix)  # B_i relative to A_j
    crossing = (o_1 * o_2 < 0) & (o_3 * o_4 < 0)
    if crossing.any():
        t = np.where(crossing, o_3 / np.where(crossing, o_3 - o_4, 1.0), t)
        u = np.where(crossing, o_1 / np.where(crossing, o_1 - o_2, 1.0), u)

    w = r + t[..., None] * d_i - u[..., None] * d_j
    d = np.asarray(np.hypot(w[..., 0], w[..., 1]))  # an array even for single pairs, as np.where gives
    if crossing.any():
        d = np.where(crossing, 0.0, d)
        w = np.where(crossing[..., None], 0.0, w)
    return d, t, u, w


def segment_distance(px_i, py_i, ux_i, uy_i, h_i, px_j, py_j, ux_j, uy_j, h_j) -> np.ndarray:
    """``segment_closest``'s distance d alone, from 1-D component arrays (the same floats, bit for bit; a NaN
    distance is NaN in both, its sign bit may differ: numpy's loops propagate NaN operands in different orders).

    The bars' ends (``ends_distance.bar_ends``) side by side, then ``ends_distance.ends_distance``.
    """
    ends_i = bar_ends(np.array((px_i, py_i), dtype=float), np.array((ux_i, uy_i), dtype=float), h_i)
    ends_j = bar_ends(np.array((px_j, py_j), dtype=float), np.array((ux_j, uy_j), dtype=float), h_j)
    p = ends_i.shape[-1]
    plan = PairPlan(np.arange(p), np.arange(p, 2 * p), 2 * p)
    return ends_distance(np.concatenate((ends_i, ends_j), axis=-1), plan)


def _sq(r_r, l_ii, l_jj, l_ij, r_i, r_j, t, u):
    """Squared distance |A_i + t d_i - A_j - u d_j|^2 from the dot products (``kernels.closest``'s expression)."""
    return r_r + t * t * l_ii + u * u * l_jj + 2 * t * r_i - 2 * u * r_j - 2 * t * u * l_ij


def _cross(a, b):
    """z component of the 2-D cross product a x b (last axis)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _split(pose):
    pose = np.asarray(pose, dtype=float)
    if pose.shape[-1:] != (3,):
        raise ValueError(f"pose has shape {pose.shape}: the last axis must be (x, y, theta) of length 3")
    return pose[..., :2], unit(pose[..., 2])


def bar_distance(pose_i, pose_j, half_length_i, half_length_j):
    """Exact minimum distance (paper eq. 1) between bars with poses ``[..., 3]``."""
    p_i, u_i = _split(pose_i)
    p_j, u_j = _split(pose_j)
    return segment_closest(p_i, u_i, half_length_i, p_j, u_j, half_length_j)[0]


def closest_points(pose_i, pose_j, half_length_i, half_length_j):
    """Closest points ``(c_i, c_j)``, each ``[..., 2]``, of two bars."""
    p_i, u_i = _split(pose_i)
    p_j, u_j = _split(pose_j)
    _, t, u, _ = segment_closest(p_i, u_i, half_length_i, p_j, u_j, half_length_j)
    h_i = np.asarray(half_length_i, dtype=float)[..., None]
    h_j = np.asarray(half_length_j, dtype=float)[..., None]
    c_i = p_i + h_i * (2 * t[..., None] - 1) * u_i
    c_j = p_j + h_j * (2 * u[..., None] - 1) * u_j
    return c_i, c_j


def distance_gradient(w, d, t, u, u_i, u_j, h_i, h_j):
    """Gradients of d w.r.t. (x_i, y_i, theta_i) and (x_j, y_j, theta_j) (eqs. 11-12)."""
    n = w / np.where(d > 0, d, 1.0)[..., None]
    alpha = np.asarray(h_i, dtype=float) * (2 * t - 1)
    beta = np.asarray(h_j, dtype=float) * (1 - 2 * u)
    g_theta_i = alpha * np.einsum("...k,...k->...", n, perp(u_i))
    g_theta_j = beta * np.einsum("...k,...k->...", n, perp(u_j))
    grad_i = np.concatenate((n, g_theta_i[..., None]), axis=-1)
    grad_j = np.concatenate((-n, g_theta_j[..., None]), axis=-1)
    return grad_i, grad_j


def bar_distance_grad(pose_i, pose_j, half_length_i, half_length_j):
    """Distance and its gradients: ``(d, grad_i, grad_j)``, gradients ``[..., 3]``."""
    p_i, u_i = _split(pose_i)
    p_j, u_j = _split(pose_j)
    d, t, u, w = segment_closest(p_i, u_i, half_length_i, p_j, u_j, half_length_j)
    grad_i, grad_j = distance_gradient(w, d, t, u, u_i, u_j, half_length_i, half_length_j)
    return d, grad_i, grad_j
