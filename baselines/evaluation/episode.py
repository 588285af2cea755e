"""Run one episode of a policy and record the swarm metrics at every step.

``run_episode`` returns an ``EpisodeRecord``: time series (one row per step,
including the start) and the episode summary that the evaluation tables use.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from barswarm_env.metrics import time_to_aggregate

#: Per-step series recorded from ``env.unwrapped.swarm_metrics()``.
SERIES = ("time", "lyapunov", "lyapunov_rate", "diameter", "min_distance", "polar_order", "nematic_order", "collisions")

#: Summary metrics of one episode, in table order.
SUMMARY = (
    "j_reduction",
    "j_max_increase",
    "final_diameter",
    "min_distance",
    "collisions",
    "steps_in_contact",
    "final_polar_order",
    "final_nematic_order",
    "time_to_aggregate",
    "cohesion_holds",
    "safety_rate",
)


#: Extra summary metric of the unicycle embodiment: largest relative robot-spacing error
#: once the first SPACING_TRANSIENT seconds are over (the paper's +-1.5 % criterion).
SPACING_SUMMARY = "max_spacing_error"
SPACING_TRANSIENT = 2.0

#: Extra summary metrics with failures on (``failures.failure_metrics`` at the episode's end): bars
#: that failed, and whether the live ones ended within ``aggregation_diameter``.
FAILURE_SUMMARY = ("failed", "live_aggregated")


def summary_keys(records) -> tuple[str, ...]:
    """SUMMARY plus the extra keys these records carry (unicycle spacing)."""
    scenario = sorted({k for r in records for k in r.summary if k not in SUMMARY and k != SPACING_SUMMARY})
    extra = tuple(k for k in (SPACING_SUMMARY, *scenario) if all(k in r.summary for r in records))
    return SUMMARY + extra


@dataclass
class EpisodeRecord:
    seed: int
    series: dict[str, np.ndarray]
    distance_to_first: np.ndarray  # (T, N): segment distance of every bar to bar_0
    summary: dict[str, float] = field(default_factory=dict)
    frames: list = field(default_factory=list)
    robot_spacing: np.ndarray | None = None  # (T, N) robot-to-robot distance of every bar (unicycle)


def wrap_crossings(theta_series: np.ndarray) -> np.ndarray:
    """(T-1,) bool: some wrapped orientation jumped across +-pi/2 between two steps.

    With the paper's consensus, J2 uses the wrapped theta and jumps there (docs/paper-departures.md,
    point 5); those steps are excluded when checking that J is non-increasing.
    """
    return np.any(np.abs(np.diff(theta_series, axis=0)) > 0.5 * np.pi, axis=1)


def run_episode(env, policy, seed: int, render_every: int = 0) -> EpisodeRecord:
    """Roll ``policy`` out on ``env`` (a barswarm parallel env) from ``reset(seed=seed)``."""
    base = env.unwrapped
    obs, _ = env.reset(seed=seed)
    rows, dist, thetas, spacing = [], [], [], []
    body = base.embodiment  # carried bars (unicycles) also record their carriers' spacing

    def record():
        m = base.swarm_metrics()
        rows.append([m[k] for k in SERIES])
        dist.append(base.distance_matrix[0])
        thetas.append(base.poses[:, 2])
        carried = body.carrier_spacing(base.body_state, base.config)
        if carried is not None:
            spacing.append(carried)
        return m

    record()
    frames = []
    step = 0
    touched = np.zeros(base.config.n_bars, dtype=bool)  # agents with a contact (bar or static) so far
    index = {name: k for k, name in enumerate(base.possible_agents)}  # failed bars leave the step's dicts
    while env.agents:
        if render_every and step % render_every == 0:
            frames.append(env.render())
        obs, _, _, _, infos = env.step(policy(obs))
        for name, info in infos.items():
            touched[index[name]] |= info["new_contacts"] + info["new_static_contacts"] > 0
        metrics = record()
        step += 1
    series = {k: np.array(col, dtype=float) for k, col in zip(SERIES, zip(*rows))}
    j = series["lyapunov"]
    steps = np.diff(j) / np.maximum(np.abs(j[1:]), 1e-12)
    steps = steps[~wrap_crossings(np.array(thetas))] if base.config.consensus == "paper" else steps
    summary = {
        "j_reduction": float(1.0 - j[-1] / j[0]),
        "j_max_increase": float(max(steps.max(initial=0.0), 0.0)),
        "final_diameter": metrics["diameter"],
        "min_distance": float(series["min_distance"].min()),
        "collisions": metrics["collisions"],
        "steps_in_contact": metrics["steps_in_contact"],
        "final_polar_order": metrics["polar_order"],
        "final_nematic_order": metrics["nematic_order"],
        "time_to_aggregate": time_to_aggregate(series["time"], series["diameter"], base.config.aggregation_diameter),
        "cohesion_holds": float(metrics["cohesion_holds"]),
        "safety_rate": float(1.0 - touched.mean()),
    }
    for key in getattr(base.scenario, "summary_metrics", ()):  # the scenario's own (e.g. the orchard's trunk contacts)
        summary[key] = float(metrics[key])
    for key in FAILURE_SUMMARY:  # with failures on: how many bars failed, whether the live ones aggregated
        if key in metrics:
            summary[key] = float(metrics[key])
    robot_spacing = None
    if spacing:
        robot_spacing = np.array(spacing)
        two_h = 2.0 * base.config.half_lengths
        after = series["time"] >= SPACING_TRANSIENT
        summary[SPACING_SUMMARY] = float(np.abs(robot_spacing[after] / two_h - 1.0).max(initial=0.0))
    return EpisodeRecord(seed, series, np.array(dist), summary, frames, robot_spacing)
