"""The expert's answers to imperfect sensing (docs/imperfections.md, "The expert under imperfect sensing").

- ``law_barrier``: the law's barrier gets a floor (``ExpertSettings.distance_floor``) when the env's has
  none, so an observed distance of 0 (a noisy pose overlapping its neighbour) gives a finite force;
- ``overlap_normal``: the direction a bar backs away in when its observed distance is exactly 0;
- ``sensing_margin``, ``robust_guard_lag``: with ``ExpertSettings(robust=True)``, the clearance kept by
  the guard on top of contact and the seconds added to its horizon, from the env's sensing noise and delays.

``settings`` is a ``swarm_law.ExpertSettings`` (not imported: ``swarm_law`` imports this module).
"""

from __future__ import annotations

import numpy as np

from barswarm_env.metrics import barrier_of


def law_barrier(config, settings) -> tuple[float, float]:
    """(offset, floor) of the barrier the expert's law uses: the env's, with ``distance_floor`` if it has none."""
    offset, floor = barrier_of(config)
    return offset, (floor if floor > 0 else settings.distance_floor)


def overlap_normal(rel):
    """Unit direction ``[..., K, 2]`` from the neighbour's midpoint to the own one (the origin), (0, 1) if they
    coincide: the direction the own bar backs away in when its observed distance is 0."""
    rel = np.asarray(rel, dtype=float)
    norm = np.hypot(rel[..., 0], rel[..., 1])
    away = -rel / np.where(norm > 0, norm, 1.0)[..., None]
    return np.where((norm > 0)[..., None], away, (0.0, 1.0))


def sensing_margin(config, settings) -> float:
    """Clearance (m) the robust guard keeps on top of contact: ``noise_sigmas`` standard deviations of the
    observed distance's error (the position noise along the normal, plus the orientation noise swinging the
    neighbour's far end by up to its half length); 0 unless ``settings.robust``."""
    if not settings.robust:
        return 0.0
    h = float(np.max(config.half_lengths))
    return settings.noise_sigmas * (config.sensing_position_noise + h * config.sensing_orientation_noise)


def robust_guard_lag(config, settings) -> float:
    """Seconds the robust guard adds to its horizon: the observation and command delays (a command acts on
    a world that many steps older than its observation, and keeps acting that much longer); 0 unless robust."""
    if not settings.robust:
        return 0.0
    return settings.delay_periods * (config.observation_delay + config.command_delay) * config.dt
