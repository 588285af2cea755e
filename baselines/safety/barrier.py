"""The filter's linear constraints: discrete-time barrier conditions per observed neighbour and trunk.

Everything is in the bar's own frame, from its observation row only. For a neighbour, the
clearance is s = d - 2 R (d the exact segment distance, R = ``contact_radius``, which for
unicycles includes the robots' discs) and the barrier h = s - margin; the pair must keep
d_next >= 2 R + margin + (1 - rate) h. The distance of two bars that do not cross is the
least of four endpoint-to-segment distances d_c (``endpoint_candidates``), each smooth with
an exact gradient g_c in the own pose, so the condition holds if every piece loses at most
A_c = (d_c - 2 R - margin) - (1 - rate) h; each bar of the pair takes half (the neighbour,
running the same filter, the other half):

    g_c . D(v)  >=  - A_c / 2 + e_i,

D(v) the bar's own displacement over the control period T predicted with its actuator's lag
(``Actuator.lag``: from the observed velocity v_prev to the commanded v at the acceleration
limits) and e_i = h_i (w_max T)^2 / 2 the largest second-order error of a rotation by up to
w_max T (every point of the bar stays within e_i of its linearised path). A trunk does not
move: the bar takes all of A = rate (D_t - R - margin), D_t the exact bar-to-disc distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from barswarm_env.scenarios.orchard.disc_distance import segment_disc_distance_grad

from ..swarm_law import neighbourhood


@dataclass(frozen=True)
class Actuator:
    """Acceleration limits of a bar's drive (linear m/s^2 per bar [N], angular rad/s^2 per bar [N]) and T."""

    linear: np.ndarray
    angular: np.ndarray
    dt: float

    def lag(self, v_prev, v, rows=slice(None)):
        """Per bar (of ``rows``) and axis, c in D = T v - c (v - v_prev): the ramp from v_prev to v, [R, 3].

        A ramp of |dv| at acceleration a takes tau = |dv| / a; when tau <= T the bar loses
        tau / 2 of the commanded motion (c = tau / 2), else it ramps all period long
        (c = T - a T^2 / (2 |dv|)). The linear axes share one ramp (the pivot's force is a vector).
        """
        t = self.dt
        dv = np.asarray(v, dtype=float) - v_prev
        speed = np.column_stack((np.hypot(dv[:, 0], dv[:, 1]), np.abs(dv[:, 2])))  # [R, 2]: linear, angular
        acc = np.column_stack((self.linear[rows], self.angular[rows]))
        tau = speed / acc
        with np.errstate(divide="ignore"):
            long = t - acc * t * t / (2.0 * np.where(speed > 0, speed, 1.0))
        c = np.where(tau <= t, 0.5 * tau, long)
        return c[:, (0, 0, 1)]


@dataclass(frozen=True)
class Barriers:
    """Per bar and constraint: gradient g [N, C, 3] (own pose), allowance h [N, C], own share [N, C], present."""

    grad: np.ndarray
    h: np.ndarray
    share: np.ndarray
    present: np.ndarray

    def concat(self, other: Barriers) -> Barriers:
        return Barriers(*(np.concatenate((a, b), axis=1) for a, b in zip(self.fields(), other.fields())))

    def fields(self):
        return (self.grad, self.h, self.share, self.present)

    def rows(self, idx) -> Barriers:
        """The constraints of bars ``idx`` only."""
        return Barriers(*(a[idx] for a in self.fields()))


def endpoint_candidates(rel, u_j, h_i, h_j):
    """The four endpoint-to-segment distances of the own bar (midpoint 0, along (1, 0)) and each slot.

    ``rel``, ``u_j`` [N, K, 2], ``h_i`` [N, 1], ``h_j`` [N, K]. Returns ``(d [N, K, 4], grad [N, K, 4, 3])``:
    own end A, own end B against the neighbour's segment, then the neighbour's ends A, B against the
    own segment, and each one's gradient with respect to the own pose (x, y, theta). The segment
    distance is their minimum (when the bars do not cross); each is smooth where it is positive.
    """
    sign = np.array((-1.0, 1.0))
    # own ends E = (s h_i, 0) against the neighbour's segment
    end = np.stack((sign * h_i, np.zeros(2) * h_i), axis=-1)[:, None, :, :]  # [N, 1, 2, 2]
    along = np.einsum("nksc,nkc->nks", end - rel[:, :, None, :], u_j)
    along = np.minimum(np.maximum(along, -h_j[..., None]), h_j[..., None])  # np.clip, without its overhead
    w_own = end - (rel[:, :, None, :] + along[..., None] * u_j[:, :, None, :])  # own point - neighbour point
    lever_own = np.broadcast_to((sign * h_i)[:, None, :], w_own.shape[:-1])  # the own point's position along the bar
    # neighbour ends F = rel + s h_j u_j against the own segment
    far = rel[:, :, None, :] + (sign * h_j[..., None])[..., None] * u_j[:, :, None, :]  # [N, K, 2, 2]
    lever_far = np.minimum(np.maximum(far[..., 0], -h_i[..., None]), h_i[..., None])
    w_far = np.stack((lever_far, np.zeros_like(lever_far)), axis=-1) - far
    w = np.concatenate((w_own, w_far), axis=2)  # [N, K, 4, 2]
    lever = np.concatenate((lever_own, lever_far), axis=2)
    d = np.hypot(w[..., 0], w[..., 1])
    n = w / np.where(d > 0, d, 1.0)[..., None]
    grad = np.concatenate((n, (lever * n[..., 1])[..., None]), axis=-1)
    return d, grad


def segment_distance(d_c, rel, u_j, h_i, h_j):
    """The exact segment distance [N, K] from the four candidates ``d_c``: their least, or 0 where the bars cross.

    They cross when the neighbour's ends lie strictly on either side of the own bar's line and the own
    ends strictly on either side of the neighbour's line (``kernels.closest``'s test).
    """
    sign = np.array((-1.0, 1.0))  # end A, end B
    ends_y = rel[..., 1, None] + sign * (h_j * u_j[..., 1])[..., None]  # the neighbour's ends' y
    # cross(u_j, E - rel) for the own ends E = (-h_i, 0), (h_i, 0)
    own = -u_j[..., 0, None] * rel[..., 1, None] - u_j[..., 1, None] * (sign * h_i[..., None] - rel[..., 0, None])
    cross = (ends_y[..., 0] * ends_y[..., 1] < 0) & (own[..., 0] * own[..., 1] < 0)
    return np.where(cross, 0.0, d_c.min(axis=-1))


def neighbour_barriers(obs, layout, contact_radius: float, margin: float, rate: float) -> Barriers:
    """The observed neighbours' constraints, four per neighbour (``endpoint_candidates``), share 1/2.

    The pair's segment distance d is the least of the four candidate distances d_c, and it stays above
    2 R + margin + (1 - rate) h (h = d - 2 R - margin) if every candidate does; candidate c may
    therefore lose h_c - (1 - rate) h, h_c = d_c - 2 R - margin, of which each bar takes half. The
    constraints carry that allowance as ``h`` with ``rate`` folded in (so ``linear_constraints`` takes rate 1).
    """
    nbh = neighbourhood(obs, layout)
    d_c, grad = endpoint_candidates(nbh.rel, nbh.u_j, nbh.h_i, nbh.h_j)
    h = segment_distance(d_c, nbh.rel, nbh.u_j, nbh.h_i, nbh.h_j) - 2.0 * contact_radius - margin
    allowance = (d_c - 2.0 * contact_radius - margin) - (1.0 - rate) * h[..., None]
    present = np.broadcast_to(nbh.present[..., None], d_c.shape)
    allowance = np.where(present, allowance, np.inf)
    k = d_c.shape[1] * 4
    return Barriers(
        grad.reshape(len(d_c), k, 3), allowance.reshape(-1, k), np.full((len(d_c), k), 0.5), present.reshape(-1, k)
    )


def trunk_barriers(centres, radius, present, half_length, contact_radius: float, margin: float, rate: float):
    """Observed trunks' constraints (share 1: a trunk does not move). ``centres`` [N, M, 2] in the own frame."""
    pose = np.zeros(centres.shape[:-1] + (3,))
    d, grad = segment_disc_distance_grad(pose, half_length[:, None], centres, radius)
    h = np.where(present, rate * (d - contact_radius - margin), np.inf)
    return Barriers(grad, h, np.ones(h.shape), present)


def linear_constraints(barriers: Barriers, scale, v_prev, lag, dt: float, curvature):
    """``(G [N, C, 3], b [N, C])`` of G a >= b on normalised actions a (v = scale * a) for the held period.

    D(v) = (T - c) v + c v_prev (``Actuator.lag``'s c, held fixed here), so
    g . D >= - share * h + e becomes (g (T - c) scale) . a >= - share * h + e - g . (c v_prev), with h the
    allowance of the barrier (the barrier rate already applied).
    Empty slots get the constraint 0 . a >= -1 (always true).
    """
    g = barriers.grad * ((dt - lag) * scale)[:, None, :]  # scale (N, 3): each bar's twist units
    b = -barriers.share * barriers.h + curvature[:, None] - np.einsum("nkc,nc->nk", barriers.grad, lag * v_prev)
    g = np.where(barriers.present[..., None], g, 0.0)
    b = np.where(barriers.present, b, -1.0)
    return g, b
