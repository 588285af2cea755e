"""Exact segment distance between an agent's bar and an observed neighbour, and its gradient, in torch.

The gated set policy (``training.sb3.gate``) needs, per neighbour slot, how fast a proposed body
velocity closes the gap: ``closing = -rate . v`` with ``rate`` the gradient of the centreline
segment distance d with respect to the agent's own pose (x, y, theta) in its own frame. Both are
computed here from the slot's observed fields only: the neighbour's midpoint ``rel`` and unit
direction (from ``rel_orientation`` = (sin, cos)) in the agent's frame, its half length, and the
agent's own half length (the own bar lies on the x axis, from -h_i to h_i).

Two segments that do not cross are closest at an endpoint of one of them, so d is the smallest of
four candidates: each endpoint of the neighbour projected onto the own bar, and each endpoint of
the own bar projected onto the neighbour (both clamped to the segment). With the own closest point
P = (s h_i, 0) and the normal n = (Q - P) / d towards the neighbour's closest point Q, moving the
own bar by (dx, dy) changes d by -n . (dx, dy) and turning it by dtheta about its midpoint by
-n_y s h_i dtheta: ``rate = (-n_x, -n_y, -n_y s h_i)``. Where several candidates tie (parallel
bars whose projections overlap, an endpoint facing an endpoint) the rate is the mean of the tied
candidates' rates: for parallel bars that is the turn about the middle of the overlap, the central
difference of d (d has a kink there). Where the centrelines cross (or touch: d = 0) the distance
is 0 around the pose and the rate is 0. Pinned by ``tests/training/sb3/test_segment_rate.py``
against shapely's distance and its finite differences.
"""

from __future__ import annotations

import torch

#: Candidates whose distance is within this many machine epsilons (of the inputs' dtype, relative to
#: 1 + d) of the smallest count as tied: rounding, not geometry, tells them apart.
TIE_ULPS = 64


def _point_to_segment(point, start, direction, half):
    """Clamped parameter in [-1, 1] and closest point on the segment ``start + t half direction``."""
    along = ((point - start) * direction).sum(-1, keepdim=True)
    t = (along / half.clamp(min=torch.finfo(half.dtype).tiny)).clamp(-1.0, 1.0)
    return t, start + t * half * direction


def segment_distance_and_rate(rel, rel_orientation, half_length, own_half_length):
    """``(d (..., 1), rate (..., 3))`` of neighbour slots against the own bar, from the slots' fields.

    ``rel`` (..., 2) and ``rel_orientation`` (..., 2: sin, cos) in the own frame, ``half_length``
    (..., 1) the neighbour's, ``own_half_length`` broadcastable to (..., 1). Differentiable in
    its inputs; nothing here is learned.
    """
    sin, cos = rel_orientation[..., :1], rel_orientation[..., 1:2]
    norm = torch.sqrt(sin * sin + cos * cos).clamp(min=torch.finfo(rel.dtype).tiny)
    u = torch.cat((cos, sin), -1) / norm
    h_i = torch.as_tensor(own_half_length, dtype=rel.dtype).expand_as(half_length)
    h_j = half_length
    ends_j = (rel + h_j * u, rel - h_j * u)
    x_axis = torch.cat((torch.ones_like(h_i), torch.zeros_like(h_i)), -1)
    origin = torch.zeros_like(rel)
    s_list, w_list = [], []
    for end in ends_j:  # a neighbour endpoint against the own bar
        s, p = _point_to_segment(end, origin, x_axis, h_i)
        s_list.append(s)
        w_list.append(end - p)
    for sign in (1.0, -1.0):  # an own endpoint against the neighbour
        end = sign * h_i * x_axis
        _, q = _point_to_segment(end, rel, u, h_j)
        s_list.append(torch.full_like(h_i, sign))
        w_list.append(q - end)
    w = torch.stack(w_list, -2)  # (..., 4, 2)
    s = torch.stack(s_list, -2)  # (..., 4, 1)
    dist = torch.linalg.vector_norm(w, dim=-1, keepdim=True)  # (..., 4, 1)
    d = dist.amin(dim=-2)  # (..., 1)
    tolerance = TIE_ULPS * torch.finfo(rel.dtype).eps * (1.0 + d.unsqueeze(-2))
    tied = (dist <= d.unsqueeze(-2) + tolerance).to(rel.dtype)
    n = w / dist.clamp(min=torch.finfo(rel.dtype).tiny)
    rates = torch.cat((-n, -n[..., 1:2] * s * h_i.unsqueeze(-2)), -1)  # (..., 4, 3)
    rate = (rates * tied).sum(-2) / tied.sum(-2)
    # the centrelines cross: the neighbour's endpoints lie on both sides of the x axis, the crossing within the bar
    y_a, y_b = ends_j[0][..., 1:2], ends_j[1][..., 1:2]
    x_a, x_b = ends_j[0][..., :1], ends_j[1][..., :1]
    straddle = y_a * y_b < 0
    x_cross = x_b + (x_a - x_b) * (y_b / torch.where(straddle, y_b - y_a, torch.ones_like(y_a)))
    crossing = (straddle & (x_cross.abs() <= h_i)) | (d <= 0)
    d = torch.where(crossing, torch.zeros_like(d), d)
    rate = torch.where(crossing, torch.zeros_like(rate), rate)
    return d, rate
