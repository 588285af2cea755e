"""The orchard expert's step-size control (Armijo on the extended local potential) as one compiled loop.

``OrchardExpertPolicy.step_scale`` in numpy evaluates, for every bar and step candidate, its
local share of J (the neighbour slots), the trunk barrier of every observed trunk and the goal
attraction, in some hundred small array operations per call: most of the orchard expert's cost.
``orchard_step_scale`` computes the same per bar in one loop, with the formulas and the order
of operations of the numpy reference (``swarm_law.local_potential``, ``disc_distance``,
``orchard_potential``; sums in numpy's pairwise order, ``law_kernel.pairwise_sum``), so that
the actions stay those of the numpy path (``tests/baselines/test_expert_actions.py``).
"""

from __future__ import annotations

import math

import numpy as np

from barswarm_env import kernels

from .law_kernel import _potential, pairwise_sum


@kernels.njit(cache=True, error_model="numpy")
def _trunk_value(g, gain, reach, reach_sq, floor):
    """``orchard_potential.trunk_barrier``'s phi(g) for a finite clearance g."""
    if g >= reach:
        return 0.0
    gc = min(max(g, floor), reach)
    value = gain * (1.0 / gc + gc / reach_sq - 2.0 / reach)
    slope = gain * (1.0 / reach_sq - 1.0 / (gc * gc))
    return value + slope * (min(g, floor) - floor)


@kernels.njit(cache=True, error_model="numpy")
def _local_value(n, px, py, rot, nbh, trunks, goal, law, orchard, slot_terms, trunk_terms):
    """Bar n's extended local potential after its bar moved by (px, py, rot) in its own frame."""
    rel, u_j, h_i, h_j, dtheta, present = nbh
    centres, radius, t_present = trunks
    attraction, repulsion, offset, floor, gain, mode = law[0], law[1], law[2], law[3], law[4], int(law[5])
    contact, t_gain, reach, reach_sq, t_floor = orchard[0], orchard[1], orchard[2], orchard[3], orchard[4]
    cx, cy = math.cos(rot), math.sin(rot)
    h = h_i[n, 0]
    k_slots = present.shape[1]
    for k in range(k_slots):
        slot_terms[k] = 0.0
        if present[n, k]:
            d = kernels.closest(px, py, cx, cy, h, rel[n, k, 0], rel[n, k, 1], u_j[n, k, 0], u_j[n, k, 1], h_j[n, k])[0]
            slot_terms[k] = _potential(d, dtheta[n, k] - rot, attraction, repulsion, offset, floor, gain, mode)
    for m in range(t_present.shape[1]):
        trunk_terms[m] = 0.0
        if t_present[n, m]:
            rx, ry = centres[n, m, 0] - px, centres[n, m, 1] - py
            t = min(max(rx * cx + ry * cy, -h), h)
            ax, ay = (px + t * cx) - centres[n, m, 0], (py + t * cy) - centres[n, m, 1]
            g = (math.sqrt(ax * ax + ay * ay) - radius[n, m]) - contact
            trunk_terms[m] = _trunk_value(g, t_gain, reach, reach_sq, t_floor)
    extra = pairwise_sum(trunk_terms, t_present.shape[1])
    if orchard[5] > 0:  # a goal: orchard_expert.goal_terms' psi at the displaced midpoint
        g_gain, smoothing, smoothing_sq, lateral = orchard[6], orchard[7], orchard[8], orchard[9]
        off, along = goal
        rx, ry = px - off[n, 0], py - off[n, 1]
        wx = rx * along[n, 0] + ry * along[n, 1]
        wy = (rx * -along[n, 1] + ry * along[n, 0]) * lateral
        extra = extra + g_gain * (math.sqrt((wx * wx + wy * wy) + smoothing_sq) - smoothing)
    return pairwise_sum(slot_terms, k_slots) + extra


@kernels.njit(cache=True, error_model="numpy")
def orchard_step_scale(velocity, nbh, trunks, goal, law, orchard, candidates, dt, armijo, out):
    """Fill ``out`` (N,) with the largest candidate whose held step of ``velocity`` (N, 3) lowers bar n's
    extended local potential by the Armijo amount, else 0.

    ``nbh``: the ``swarm_law.Neighbourhood`` arrays (rel, u_j, h_i, h_j, dtheta, present); ``trunks``:
    (centres, radius, present) of ``trunk_view``; ``goal``: (offset, rows' direction), (N, 2) each;
    ``law``: as ``law_kernel.law_velocities``; ``orchard``: (contact radius, trunk repulsion, reach,
    reach^2, clearance floor, has goal, goal gain, smoothing, smoothing^2, lateral weight).
    """
    slot_terms = np.empty(nbh[5].shape[1])
    trunk_terms = np.empty(trunks[2].shape[1])
    for n in range(velocity.shape[0]):
        vx, vy, vw = velocity[n, 0], velocity[n, 1], velocity[n, 2]
        now = _local_value(n, 0.0, 0.0, 0.0, nbh, trunks, goal, law, orchard, slot_terms, trunk_terms)
        speed_sq = vx * vx + vy * vy + vw * vw
        out[n] = 0.0
        for c in range(len(candidates)):
            tau = candidates[c]
            step = tau * dt
            value = _local_value(n, step * vx, step * vy, step * vw, nbh, trunks, goal, law, orchard, slot_terms,
                                 trunk_terms)  # fmt: skip
            if value <= now - armijo * tau * dt * speed_sq:
                out[n] = tau
                break


@kernels.njit(cache=True, error_model="numpy")
def trunk_terms(h, centres, radius, present, orchard, velocity, clearance, rate):
    """``OrchardExpertPolicy.trunk_terms`` for all bars in one call: fill ``velocity`` (N, 3) with the trunk
    barrier's descent direction, ``clearance`` (N, M) with g (inf in empty slots) and ``rate`` (N, M, 3) with
    the gradient of the distance in the own pose (``disc_distance.segment_disc_distance_grad`` of the bar
    at rest, at the origin along (1, 0), in numpy's order of operations). ``orchard`` as in ``orchard_step_scale``.
    """
    contact, t_gain, reach, reach_sq, t_floor = orchard[0], orchard[1], orchard[2], orchard[3], orchard[4]
    for n in range(present.shape[0]):
        vx, vy, vw = 0.0, 0.0, 0.0
        for m in range(present.shape[1]):
            cx, cy = centres[n, m, 0], centres[n, m, 1]
            t = min(max(cx * 1.0 + cy * 0.0, -h[n]), h[n])
            ax, ay = (0.0 + t * 1.0) - cx, (0.0 + t * 0.0) - cy
            gap = math.sqrt(ax * ax + ay * ay)
            nx, ny = (ax / gap, ay / gap) if gap > 0.0 else (0.0, 0.0)
            rate[n, m, 0], rate[n, m, 1], rate[n, m, 2] = nx, ny, t * (nx * -0.0 + ny * 1.0)
            g = (gap - radius[n, m]) - contact if present[n, m] else np.inf
            clearance[n, m] = g
            slope = 0.0
            if present[n, m] and g < reach:  # ``trunk_barrier``'s phi'(g), 0 from the reach on
                gc = min(max(g, t_floor), reach)
                slope = t_gain * (1.0 / reach_sq - 1.0 / (gc * gc))
            vx += slope * rate[n, m, 0]
            vy += slope * rate[n, m, 1]
            vw += slope * rate[n, m, 2]
        velocity[n, 0], velocity[n, 1], velocity[n, 2] = -vx, -vy, -vw
