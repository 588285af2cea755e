"""The evaluation core: one rollout, one set of per-episode metrics, one statistic, one set of writers.

``barswarm-eval`` (``baselines.evaluate``), its size sweep (``--sizes``,
``baselines.size_sweep``), its field sweep (``--sweep``, ``baselines.field_sweep``),
``training.compare`` (with or without ``--sizes``) and the training callback
(``training.sb3.callbacks``) all go through it:

* ``rollout``: seeded episodes of named policies -> ``Episode`` (metric record + time series);
* ``metrics``: the per-episode metric record and the list of metrics;
* ``aggregate``: mean with a 95 % Student-t confidence interval, n, min and max;
* ``writers``: JSON, CSV, JSON lines and the markdown tables;
* ``plots``: Fig. 1 of one episode, metrics over time, a metric against N, training curves;
* ``sizes``: size sweeps on ``barswarm_env.sizing.sized_kwargs``.
* ``field_sweep``: degradation curves over one config field (``--sweep FIELD=v1,v2``).

See docs/evaluation.md.
"""

from .aggregate import aggregate, mean_ci
from .metrics import METRICS, episode_row, metric_keys
from .rollout import Entry, Episode, EpisodeError, evaluate, named_entry

__all__ = [
    "METRICS",
    "Entry",
    "Episode",
    "EpisodeError",
    "aggregate",
    "episode_row",
    "evaluate",
    "mean_ci",
    "metric_keys",
    "named_entry",
]
