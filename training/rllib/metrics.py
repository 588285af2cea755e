"""``metrics.csv`` of an RLlib run: one row per iteration from ``Algorithm.train()``'s result.

Columns: env steps sampled, seconds, env steps/s, mean episode return, and the swarm metrics
of the training episodes that ended in the iteration (``training.rllib.callbacks``); with
``--shield``, their mean intervention rate and change (``shield_*``, NaN without the filter). On
``--resume`` the file is cut back to the restored checkpoint's iteration and continued.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from ..core.shield import STAT_NAMES

METRICS_NAME = "metrics.csv"

#: Swarm metrics of a training episode, as logged under ``env_runners/swarm/<name>``.
SWARM_METRICS = (
    "j_reduction",
    "final_diameter",
    "collisions",
    "steps_in_contact",
    "final_polar_order",
    "lyapunov_drop",
)

#: With --shield: the safety filter's interventions in the episodes (``env_runners/shield/<name>``; NaN without it).
SHIELD_FIELDS = tuple(f"shield_{name}" for name in STAT_NAMES)

METRICS_FIELDS = (
    "iteration",
    "env_steps",
    "env_steps_total",
    "agent_steps",
    "seconds",
    "env_steps_per_s",
    "episodes",
    "episode_return_mean",
    "agent_return_mean",
    *SWARM_METRICS,
    *SHIELD_FIELDS,
)


def _get(result: dict, *keys, default=math.nan):
    for k in keys:
        if not isinstance(result, dict) or k not in result:
            return default
        result = result[k]
    return result


def iteration_row(result: dict, seconds: float, n_bars: int) -> dict:
    """One ``metrics.csv`` row from an ``Algorithm.train()`` result."""
    runners = result.get("env_runners", {})
    env_steps = int(_get(runners, "num_env_steps_sampled", default=0))
    agent_steps = _get(runners, "num_agent_steps_sampled", default={})
    episode_return = float(_get(runners, "episode_return_mean"))
    row = {
        "iteration": int(result["training_iteration"]),
        "env_steps": env_steps,
        "env_steps_total": int(_get(result, "num_env_steps_sampled_lifetime", default=0)),
        "agent_steps": int(sum(agent_steps.values())) if isinstance(agent_steps, dict) else int(agent_steps),
        "seconds": round(seconds, 3),
        "env_steps_per_s": round(env_steps / max(seconds, 1e-9), 1),
        "episodes": int(_get(runners, "num_episodes", default=0)),
        "episode_return_mean": episode_return,
        "agent_return_mean": episode_return / n_bars,
    }
    for key in SWARM_METRICS:
        row[key] = float(_get(runners, "swarm", key))
    for key, name in zip(SHIELD_FIELDS, STAT_NAMES):
        row[key] = float(_get(runners, "shield", name))
    return row


def format_row(row: dict) -> str:
    return (
        f"iter {row['iteration']:3d}: {row['env_steps']} env steps in {row['seconds']:.1f} s "
        f"({row['env_steps_per_s']:.0f} env steps/s, {row['env_steps_total']} in all); "
        f"episode return {row['episode_return_mean']:.3g} ({row['agent_return_mean']:.3g} per bar); "
        f"J reduction {row['j_reduction']:.3f}, final diameter {row['final_diameter']:.2f} m, "
        f"collisions {row['collisions']:.2f}, polar order {row['final_polar_order']:.3f}"
    )


def metrics_file(out: Path, done_iterations: int | None):
    """metrics.csv for this segment: new (``done_iterations`` None), or cut back to that iteration and continued."""
    path = out / METRICS_NAME
    if done_iterations is None:
        fh = path.open("w", newline="")
        csv.DictWriter(fh, fieldnames=METRICS_FIELDS).writeheader()
        return fh
    rows = []
    if path.exists():
        with path.open(newline="") as old:
            rows = [r for r in csv.DictReader(old) if int(r["iteration"]) <= done_iterations]
    fh = path.open("w", newline="")
    writer = csv.DictWriter(fh, fieldnames=METRICS_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    return fh
