"""Near-contact weighting of the behaviour-cloning loss: rows where a bar is close to a neighbour count more.

The expert's clearance barrier and its clearance guard act where two bars are close; those rows are a
small share of an episode (most steps of an aggregated swarm are alike and far from contact), so a
plain mean squared error fits them least. ``NearContactWeight(weight=w, clearance=c)`` gives every
(step, agent) row whose smallest clearance to an observed neighbour (segment ``distance`` minus twice the
env's ``contact_radius``, over the present slots) is below ``c`` the weight ``w`` in the loss, the other
rows 1 (``training.sb3.imitation.behaviour_clone``: per minibatch sum(w_i e_i) / sum(w_i), e_i the
row's action MSE). The validation MSE stays unweighted, comparable across runs.

``training.train --bc-near-weight W --bc-near-clearance C``; the default weight 1 is off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from barswarm_env.observations import NEIGHBOR


@dataclass(frozen=True)
class NearContactWeight:
    """Loss weight of the near-contact rows (``training.train``'s ``--bc-near-*`` take their defaults from here)."""

    #: Loss weight of a row whose smallest clearance is below ``clearance`` (1: every row alike, off).
    weight: float = 1.0
    #: Clearance [m] below which a row is near contact: a bar's radius.
    clearance: float = 0.02

    @property
    def active(self) -> bool:
        return self.weight != 1

    def check(self) -> None:
        """Raise ``TypeError`` (wrong type) or ``ValueError`` naming the field, the value and what is allowed."""
        for name, ok, allowed in (
            ("weight", lambda v: v >= 1, ">= 1 (1: off)"),
            ("clearance", lambda v: v > 0, "> 0 (metres)"),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{name}={value!r} is invalid: must be a number {allowed}")
            if not (math.isfinite(value) and ok(value)):
                raise ValueError(f"{name}={value!r} is invalid: must be {allowed}")

    def row_weights(self, min_clearance: np.ndarray) -> np.ndarray:
        """(rows,) float32: ``weight`` where ``min_clearance`` < ``clearance``, else 1."""
        return np.where(np.asarray(min_clearance) < self.clearance, self.weight, 1.0).astype(np.float32)


def min_clearance(obs: np.ndarray, layout, contact_radius: float) -> np.ndarray:
    """(rows,) float32: per observation row, the smallest ``distance - 2 contact_radius`` over its present
    neighbour slots (``layout``: the env's ``ObservationLayout``); +inf with no neighbour present."""
    block = layout.neighbor_block(obs)
    present = block[..., NEIGHBOR.present][..., 0] > 0
    distance = np.where(present, block[..., NEIGHBOR.distance][..., 0], np.inf)
    return (distance.min(axis=-1, initial=np.inf) - 2.0 * contact_radius).astype(np.float32)
