"""Pair features of the set policy: per neighbour slot, the quantities the expert's pair law is a function of.

The expert (``baselines.swarm_law`` with ``barrier="clearance"``) sums over its neighbours a
pair force a d - b / c^2 on the clearance c = d - 2 r (d the slot's segment ``distance``,
r the env's ``contact_radius``), and its clearance guard scales the command by the smallest
clearance over closing rate. A ReLU encoder fed d alone fits 1 / c poorly where it matters
(near contact, c -> 0); fed c and 1 / c it need not. ``PAIR_FEATURES`` names what
``training.sb3.set_policy.SetFeaturesExtractor(pair_features=...)`` appends to each slot's encoder
input (``training.train --policy set --set-pair clearance --set-pair inverse_clearance``):

* ``clearance``: c = d - 2 r [m] (negative when the bodies overlap);
* ``inverse_clearance``: 1 / max(c, ``INVERSE_CLEARANCE_FLOOR``) [1/m], bounded at and
  beyond contact so that an overlap gives a large finite input, not a sign flip;
* ``bounded_inverse_clearance``: s / (s + max(c, 0)) with s = ``BOUNDED_CLEARANCE_SCALE``
  (dimensionless, in (0, 1]): 1 at and beyond contact, 1/2 at c = s, about s / c far away. The
  inverse clearance saturated, so that no slot's input leaves [0, 1] however crowded the swarm
  (in a 30-bar aggregate many neighbours sit near the 1 / c floor, far beyond the inputs a
  policy trained at 20 bars saw, and the sum pool adds them up).

A run without pair features (every run before they existed) records none and loads as before.
"""

from __future__ import annotations

import math

import torch

#: The pair features a set policy may append to each slot's encoder input, in this order.
PAIR_FEATURES = ("clearance", "inverse_clearance", "bounded_inverse_clearance")
#: Clearance [m] below which ``inverse_clearance`` stops growing: a quarter of a bar's radius (0.02 m).
INVERSE_CLEARANCE_FLOOR = 0.005
#: Clearance [m] at which ``bounded_inverse_clearance`` is 1/2: a bar's radius.
BOUNDED_CLEARANCE_SCALE = 0.02


def check_pair_features(names) -> tuple[str, ...]:
    """``names`` as a tuple of distinct names from ``PAIR_FEATURES``; ``ValueError`` naming the value otherwise."""
    if isinstance(names, str) or not all(isinstance(p, str) for p in names):
        raise ValueError(f"pair_features={names!r} is invalid: a list of names from {', '.join(PAIR_FEATURES)}")
    names = tuple(names)
    if len(set(names)) != len(names) or not set(names) <= set(PAIR_FEATURES):
        raise ValueError(
            f"pair_features={list(names)!r} is invalid: distinct names from {', '.join(PAIR_FEATURES)} (or none)"
        )
    return names


def check_contact_radius(contact_radius, pair_features: tuple[str, ...]) -> float | None:
    """The contact radius the features subtract (needed only with pair features); ``ValueError`` otherwise."""
    if not pair_features:
        if contact_radius is not None:
            raise ValueError(f"contact_radius={contact_radius!r} is invalid without pair_features: leave it None")
        return None
    if isinstance(contact_radius, bool) or not isinstance(contact_radius, (int, float)):
        raise ValueError(f"contact_radius={contact_radius!r} is invalid with pair_features: must be a number >= 0")
    if not (math.isfinite(contact_radius) and contact_radius >= 0):
        raise ValueError(f"contact_radius={contact_radius!r} is invalid: must be finite and >= 0")
    return float(contact_radius)


def pair_feature_values(distance: torch.Tensor, pair_features: tuple[str, ...], contact_radius: float) -> torch.Tensor:
    """``(..., len(pair_features))``: the named features of slots whose segment distance is ``distance`` (..., 1)."""
    clearance = distance - 2.0 * contact_radius
    values = {
        "clearance": clearance,
        "inverse_clearance": 1.0 / clearance.clamp(min=INVERSE_CLEARANCE_FLOOR),
        "bounded_inverse_clearance": BOUNDED_CLEARANCE_SCALE / (BOUNDED_CLEARANCE_SCALE + clearance.clamp(min=0.0)),
    }
    return torch.cat([values[name] for name in pair_features], dim=-1)
