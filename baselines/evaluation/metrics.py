"""Per-episode metric records: what every evaluation table, file and plot reports.

One finished episode becomes one flat record (``episode_row``): ``n_bars``,
``policy``, ``seed`` (the ``KEYS``), then every metric. The metrics are the
episode summary of ``episode.run_episode`` (whatever keys it carries,
including an embodiment's extras such as ``max_spacing_error``) followed by the
``DERIVED`` metrics computed here from the record and the env's final state.

``METRICS`` gives the table order and a one-line meaning of every metric; a metric
that is not listed there still appears, after the listed ones.

To add a metric: add a key to the summary in ``run_episode`` or, when it needs only
the finished episode, a ``Derived`` entry below; then a line in ``METRICS``. Every
command (``barswarm-eval``, its ``--sizes`` sweep, ``training.compare`` and the
training callbacks) reports it from then on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from barswarm_env.metrics import edge_potential_floor

#: Fields of a record that identify the episode (not metrics).
KEYS = ("n_bars", "policy", "seed")

#: Table order and meaning of the metrics (unit in brackets).
METRICS = {
    "j_reduction": "1 - J_end / J_0: how much of the potential J the episode removed",
    "j_reduction_bound": (
        "1 - E * (least potential of one edge) / J_0, E the final graph's edges: no policy's j_reduction can exceed it"
    ),
    "j_max_increase": "largest relative one-step increase of J (steps where a wrapped theta crosses +-pi/2 excluded)",
    "final_diameter": "largest segment distance between two bars at the end [m]",
    "min_distance": "smallest segment distance between two bars over the episode [m]",
    "collisions": "contact events (a pair that starts touching) over the episode",
    "steps_in_contact": "steps with at least one pair in contact",
    "safety_rate": "share of the agents that had no contact (with a bar or a static body) in the episode",
    "min_clearance": (
        "min_distance - 2 contact_radius: the smallest gap between two bars' bodies (unicycles: their envelopes, "
        "robots included) over the episode [m]"
    ),
    "safe_success": (
        "1 if the episode succeeded (orchard_transit: success; otherwise: aggregated) with no contact at all"
    ),
    "intervention_rate": "shielded policies: agent-steps whose action the safety filter changed / agent-steps",
    "intervention_size": "shielded policies: mean |filtered - proposed action| over the changed agent-steps",
    "fallback_rate": "shielded policies: agent-steps stopped because no action met the filter / agent-steps",
    "final_polar_order": "|mean of exp(i theta)| at the end",
    "final_nematic_order": "|mean of exp(2 i theta)| at the end",
    "time_to_aggregate": "first time from which the diameter stays <= aggregation_diameter [s]; inf if never",
    "aggregated": "1 if time_to_aggregate is finite, else 0 (its mean is the fraction of episodes)",
    "cohesion_holds": "1 if every final pairwise distance is within Theorem 2's bound",
    "clusters": "connected components of the final proximity graph (pairs within interaction_radius)",
    "max_spacing_error": "unicycles: largest |robot-to-robot distance / 2h - 1| after the first 2 s",
    "static_collisions": "contact events of a bar (or its robots) with a scenario's static body (orchard: a trunk)",
    "min_trunk_clearance": "orchard: smallest gap between a bar's body and a trunk over the episode [m]",
    "success": "orchard_transit: 1 if every bar was in the goal disc with the swarm aggregated at some step",
    "time_to_goal": "orchard_transit: first time of success [s]; inf if never",
}


def components(n: int, edges: np.ndarray) -> int:
    """Number of connected components of the graph on ``n`` nodes with ``edges`` (E, 2)."""
    labels = np.arange(n)
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    while True:
        low = np.minimum(labels[edges[:, 0]], labels[edges[:, 1]])
        new = labels.copy()
        np.minimum.at(new, edges[:, 0], low)
        np.minimum.at(new, edges[:, 1], low)
        new = new[new]  # pointer jumping: follow labels to their own label
        if np.array_equal(new, labels):
            return int(len(np.unique(labels)))
        labels = new


def final_clusters(env) -> int:
    """Connected components of the proximity graph (d_ij <= interaction_radius) of the env's current state."""
    base = env.unwrapped
    d = base.distance_matrix
    i, j = np.triu_indices(base.config.n_bars, 1)
    close = d[i, j] <= base.config.interaction_radius
    return components(base.config.n_bars, np.stack((i[close], j[close]), axis=1))


@dataclass(frozen=True)
class Derived:
    """A metric computed from the finished episode: ``compute(record, env) -> float``."""

    key: str
    compute: Callable


def safe_success(record, env) -> float:
    """1 if the episode succeeded (the scenario's ``success`` if it has one, else aggregated) with no contact."""
    s = record.summary
    done = s["success"] if "success" in s else float(math.isfinite(s["time_to_aggregate"]))
    contacts = s["collisions"] + s.get("static_collisions", 0.0)
    return float(done > 0.0 and contacts == 0.0)


DERIVED = (
    Derived("aggregated", lambda record, env: float(math.isfinite(record.summary["time_to_aggregate"]))),
    Derived(
        "min_clearance",
        lambda record, env: float(record.summary["min_distance"] - 2.0 * env.unwrapped.config.contact_radius),
    ),
    Derived("safe_success", safe_success),
    Derived("clusters", lambda record, env: float(final_clusters(env))),
    Derived("j_reduction_bound", lambda record, env: j_reduction_bound(record, env)),
)


def j_reduction_bound(record, env) -> float:
    """The largest j_reduction any policy could have reached: J_end >= E * ``edge_potential_floor``."""
    j0 = float(record.series["lyapunov"][0])
    if not j0 > 0.0:
        return math.nan
    return 1.0 - len(env.unwrapped.edges) * edge_potential_floor(env.unwrapped.config) / j0


def episode_row(record, env, policy: str, actor=None) -> dict:
    """The metric record of a finished episode of ``policy`` (``env`` still in its final state).

    ``actor``: the policy object that ran the episode; if it has ``episode_metrics()`` (a shielded
    policy's intervention counts, ``baselines.safety.shield``), its entries are metrics too.
    """
    row = {"n_bars": env.unwrapped.config.n_bars, "policy": policy, "seed": int(record.seed)}
    row.update({k: float(v) for k, v in record.summary.items()})
    row.update({d.key: d.compute(record, env) for d in DERIVED})
    own = getattr(actor, "episode_metrics", None)
    if callable(own):
        row.update({k: float(v) for k, v in own().items()})
    return row


#: Metrics only some policies have (a shielded policy's intervention counts): in a table where one row
#: has them, ``complete`` gives the other rows nan (printed ``nan (n=0)``: not applicable).
OPTIONAL = ("intervention_rate", "intervention_size", "fallback_rate")


def complete(rows) -> list[dict]:
    """``rows`` with every ``OPTIONAL`` metric that some row has added as nan to the rows without it."""
    rows = list(rows)
    present = [k for k in OPTIONAL if any(k in r for r in rows)]
    if not present or all(k in r for r in rows for k in present):
        return rows
    return [{**r, **{k: math.nan for k in present if k not in r}} for r in rows]


def metric_keys(rows) -> tuple[str, ...]:
    """Metrics present in every row: those of ``METRICS`` in its order, then any others in first-seen order."""
    if not rows:
        return ()
    common = [k for k in rows[0] if k not in KEYS and all(k in r for r in rows)]
    return tuple(k for k in METRICS if k in common) + tuple(k for k in common if k not in METRICS)
