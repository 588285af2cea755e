"""Failed bars: which bars fail at the start of each step (at a given step, or at a rate).

A bar fails at the start of a step: from then on its actions are ignored and replaced by 0
(its actuators hold it still: it stays in the world as a braked body the others may push with at
most the actuator force, and the others still sense it as a neighbour). The env reports it
``terminated`` in that step and removes it from ``env.agents`` (the PettingZoo way).

- ``failure_step`` > 0: at the start of step ``failure_step`` (1 for the first step after the
  reset), ``failure_count`` live bars, drawn uniformly without replacement (all the live ones if
  fewer are left), fail;
- ``failure_rate`` > 0: at the start of every step each live bar fails with that probability.

Random numbers come from the generator passed in (the env's ``np_random``): the rate's N
uniforms every step, then the choice at ``failure_step``; nothing is drawn when both are off.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

#: Config fields of the failure models (off at their defaults).
FAILURE_FIELDS = ("failure_step", "failure_count", "failure_rate")


class FailureModel:
    """The config's failure models for one env: ``draw`` at the start of every step."""

    def __init__(self, cfg):
        self.n = cfg.n_bars
        self.step, self.count, self.rate = cfg.failure_step, cfg.failure_count, cfg.failure_rate
        self.active = self.step > 0 or self.rate > 0

    def draw(self, cycle: int, failed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N,) bool: the bars that fail at the start of step ``cycle + 1`` (``failed``: those already failed)."""
        newly = np.zeros(self.n, dtype=bool)
        if self.rate > 0:
            newly = (rng.random(self.n) < self.rate) & ~failed
        if cycle + 1 == self.step:
            live = np.flatnonzero(~(failed | newly))
            newly[rng.choice(live, size=min(self.count, len(live)), replace=False)] = True
        return newly


def failure_metrics(failed: np.ndarray, state: np.ndarray, theta: np.ndarray, cfg) -> dict[str, float]:
    """``swarm_metrics`` entries when failures are on: how many failed, and whether the live bars aggregate.

    ``live_diameter``: the largest segment distance between two live bars (nan with fewer than two),
    by ``snapshot.pair_distance_extremes`` over the live bars (memory O(N)); ``live_aggregated``:
    it is at most ``aggregation_diameter``.
    """
    from .snapshot import pair_distance_extremes

    live = np.flatnonzero(~failed)
    if len(live) >= 2:
        swarm = SimpleNamespace(n_bars=len(live), half_lengths=cfg.half_lengths[live])  # the live bars only
        diameter = pair_distance_extremes(state[live], theta[live], swarm)[1]
    else:
        diameter = float("nan")
    return {
        "failed": int(failed.sum()),
        "live_diameter": diameter,
        "live_aggregated": bool(diameter <= cfg.aggregation_diameter),
    }
