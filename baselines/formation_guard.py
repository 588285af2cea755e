"""A formation-aware neighbour clearance guard for the orchard expert in transit (beyond the paper).

The aggregation expert's clearance guard (``baselines.swarm_law.guard_scale``) lets a bar close
each neighbour's clearance c_ik = d_ik - 2 r by at most ``guard_fraction`` of its half of it over
the guard's horizon H, as if the neighbour stood still:

    closing_ik = -rate_ik . v_i  <=  allowed_ik = fraction * c_ik / (2 H),

with rate_ik the gradient of d_ik in the own pose (x, y, theta). In transit every bar is also
pulled towards the goal; a swarm moving in formation along that pull keeps its distances (a
common translation changes no distance), yet the guard above scales it down to a few cm/s.

Each agent computes from its own observation the goal pull of every neighbour (the attraction
depends only on the midpoint, and a neighbour's midpoint is its observed relative position:
``OrchardExpertPolicy.goal_split``), and takes as the swarm's common translation C the mean of
the saturated pulls of itself and its present neighbours (with every bar observing every other,
the complete graph of the presets, all bars compute the same C). The bar's command is

    v = C + R,   R = g (law + trunk barrier) + g * deviation_gain * (c_i - C),

with g the embodiment's law gain (``unicycle_law_gain`` for unicycles, 1 for bars) and c_i the
own saturated pull: C, a rigid motion of the swarm, is not slowed; the own pull's deviation from
it changes the swarm's shape like the law (with lateral weight w it squeezes the swarm onto the
goal's line), so it is slowed with the law. Then it is guarded in two parts (``formation_guard``):

    credit_ik = share * taper(c_ik) * max(0, -rate_ik,xy . C)      (what k's own C takes away again)
    alpha = largest in [0, 1] with alpha * closing_ik(C) <= allowed_ik + credit_ik for all k,
    s     = largest in [0, 1] with s * closing_ik(R) <= what alpha * C leaves of it,

v' = alpha C + s R, scaled down again to the speed limits. The step-size control (Armijo) scales
R only: its pair terms are those of the neighbours moving by C too; its trunk and goal terms are
also evaluated for R alone (the trunk guard, after this one, covers all of v'). The swarm keeps
its common speed; only the motion relative to it is throttled.

Safety: a neighbour may not follow C (its trunk guard, a bar ahead, its robots' lag). Then the
credit is a closing the pair's guard does not cover, so it is tapered to 0 over the clearance,
``taper(c) = clip((c - margin) / margin, 0, 1)``: within ``margin`` of contact the guard is the
aggregation expert's, which assumes nothing about the neighbour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FormationGuard:
    """Settings of the formation-aware neighbour guard (orchard transit only)."""

    #: Use it (False: the aggregation expert's guard, neighbours assumed still, and the whole pull
    #: unslowed: the expert without this guard).
    enabled: bool = True
    #: Share of the common drift's closing rate credited (0: the plain guard).
    share: float = 1.0
    #: Clearance (m) below which nothing is credited; the credit reaches ``share`` at twice it.
    margin: float = 0.02
    #: The own pull's deviation from the common one changes the swarm's shape, like the law: it is
    #: slowed by the law's gain (``unicycle_law_gain`` with unicycles) times this factor. Chosen on
    #: seeds 9000-9019 among 0.5, 1.0 and 2.0: only 0.5 reached the goal in every tuning episode.
    deviation_gain: float = 0.5

    def __post_init__(self):
        if not 0.0 <= self.share <= 1.0:
            raise ValueError(f"FormationGuard.share={self.share!r} is invalid: must be in [0, 1]")
        if not self.deviation_gain >= 0.0:
            raise ValueError(f"FormationGuard.deviation_gain={self.deviation_gain!r} is invalid: must be >= 0")
        if not self.margin > 0.0:
            raise ValueError(f"FormationGuard.margin={self.margin!r} is invalid: must be > 0")


def saturate_drift(drift, max_speed: float):
    """Translations ``[..., 2]`` scaled down (each as a whole) to at most ``max_speed``."""
    speed = np.linalg.norm(drift, axis=-1, keepdims=True)
    return drift / np.maximum(1.0, speed / max_speed)


def common_drift(own_drift, neighbour_drift, present):
    """Mean [N, 2] of the saturated goal pulls of the own bar and its present neighbours (own frame)."""
    total = own_drift + np.einsum("nk,nkc->nc", present.astype(float), neighbour_drift)
    return total / (1.0 + present.sum(axis=-1))[:, None]


def formation_credit(rate, common, clearance, share: float, margin: float):
    """Credited closing rate ``[N, K]`` (m/s, >= 0) of the common translation (see the module docstring).

    ``rate`` [N, K, 3]: gradient of d_ik in the own pose; ``common`` [N, 2] (own frame);
    ``clearance`` [N, K] (inf in empty slots).
    """
    closing = np.maximum(-np.einsum("nkc,nc->nk", rate[..., :2], common), 0.0)
    with np.errstate(invalid="ignore"):
        taper = np.clip((clearance - margin) / margin, 0.0, 1.0)
    return np.where(np.isfinite(clearance), share * taper * closing, 0.0)


def _ratio(closing, allowed):
    """Per bar, the largest factor in [0, 1] with factor * closing <= allowed for every slot (allowed >= 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(closing > allowed, allowed / closing, 1.0)
    return np.clip(np.min(ratio, axis=-1, initial=1.0), 0.0, 1.0)


def formation_guard(velocity, drift_part, d, rate, bar_radius: float, horizon: float, fraction: float, credit):
    """Guarded velocity [N, 3]: each neighbour's clearance closes within its share plus the credit.

    ``velocity`` = ``drift_part`` (the goal pull in the command) + the rest (the law's terms). The
    drift part is kept whole where the allowance covers it, else scaled by the largest factor that
    fits; the rest is then scaled to what is left, so the swarm keeps its common speed while the
    guard throttles only the motion relative to it.
    """
    closing_drift = -np.einsum("nkc,nc->nk", rate, drift_part)
    closing_rest = -np.einsum("nkc,nc->nk", rate, velocity - drift_part)
    allowed = fraction * 0.5 * np.maximum(d - 2.0 * bar_radius, 0.0) / horizon + credit
    alpha = _ratio(closing_drift, allowed)
    left = np.maximum(allowed - alpha[:, None] * np.maximum(closing_drift, 0.0), 0.0)
    # a drift that opens a clearance (closing_drift < 0) lets the rest close by as much more
    left = left + np.maximum(-alpha[:, None] * closing_drift, 0.0)
    rest = _ratio(closing_rest, left)
    return alpha[:, None] * drift_part + rest[:, None] * (velocity - drift_part)
