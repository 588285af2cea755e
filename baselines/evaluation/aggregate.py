"""The one statistic of every evaluation table: mean with a 95 % Student-t confidence interval.

For each metric of a group of episodes (one policy, or one policy at one size),
``mean_ci`` reports over the episodes whose value is finite:

* ``mean`` and the two-sided 95 % Student-t interval ``ci_low``, ``ci_high``:
  mean -+ t_{0.975, n-1} s / sqrt(n), with s the sample standard deviation
  (ddof = 1); with one value the interval is nan, with equal values it is the value;
* ``n``: how many values were finite (``time_to_aggregate`` is inf in an episode
  that never aggregated, ``j_reduction`` nan when J_0 = 0), and ``episodes``: how many
  there were, so that ``aggregated`` (the fraction that did) and ``n`` tell the rest;
* ``min`` and ``max`` of the finite values (worst cases the documentation quotes).

The t interval assumes roughly normal episode means; on counts that are mostly 0
its lower bound can fall below 0. No scipy: the quantile comes from a table to
df = 30 and Fisher's expansion beyond (checked against scipy in the tests).
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import complete, metric_keys

#: Two-sided 95 % Student t quantiles t_{0.975, df} for df = 1 ... 30.
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
#: Standard normal quantile z_{0.975}.
_Z975 = 1.959963984540054
#: Statistics ``mean_ci`` reports, in order.
STATS = ("mean", "ci_low", "ci_high", "n", "episodes", "min", "max")


def t_quantile_975(df: int) -> float:
    """t_{0.975} with ``df`` degrees of freedom (table to 30, Fisher's expansion beyond)."""
    if df < 1:
        return math.nan
    if df <= len(_T975):
        return _T975[df - 1]
    z = _Z975
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def mean_ci(values) -> dict:
    """``STATS`` of ``values`` (see the module docstring); non-finite values are counted, not averaged."""
    v = np.asarray(values, dtype=float).ravel()
    episodes = len(v)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        nan = math.nan
        return {"mean": nan, "ci_low": nan, "ci_high": nan, "n": 0, "episodes": episodes, "min": nan, "max": nan}
    mean = float(v.mean())
    half = t_quantile_975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return {
        "mean": mean,
        "ci_low": mean - half,
        "ci_high": mean + half,
        "n": n,
        "episodes": episodes,
        "min": float(v.min()),
        "max": float(v.max()),
    }


def group(rows, by=("policy",)) -> dict[tuple, list[dict]]:
    """Rows grouped by the values of the fields ``by``, groups in first-seen order."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in by), []).append(r)
    return groups


def aggregate(rows, by=("policy",)) -> dict[tuple, dict[str, dict]]:
    """{group: {metric: mean_ci(...)}} over the rows of each group, for the metrics every row has."""
    rows = complete(rows)
    keys = metric_keys(rows)
    return {g: {k: mean_ci([r[k] for r in members]) for k in keys} for g, members in group(rows, by).items()}
