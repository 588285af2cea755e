"""The one evaluation package: the command, its options, one rollout, one set of metrics, sweeps, writers.

``barswarm-eval`` (``python -m baselines.evaluate``, ``cli``) in its three modes (one setting,
``--sizes``, ``--sweep FIELD=v1,v2``), ``training.compare`` (with or without ``--sizes``) and
the training callback (``training.sb3.callbacks``) all go through it:

* ``cli``: ``barswarm-eval``'s ``main`` and its three modes;
* ``options``: the options every evaluation command shares, and ``barswarm-eval``'s own;
* ``command_line``: one-line errors (exit status 2) and argparse types, for every script;
* ``out_dirs``: the ``--out`` folder of every script (new or empty, ``--overwrite``);
* ``episode``: one episode of a policy -> ``EpisodeRecord`` (time series and summary);
* ``rollout``: seeded episodes of named policies -> ``Episode`` (metric record + time series);
* ``metrics``: the per-episode metric record and the list of metrics;
* ``aggregate``: mean with a 95 % Student-t confidence interval, n, min and max;
* ``writers``: JSON, CSV, JSON lines, the markdown tables and the files of one setting;
* ``plots``: Fig. 1 of one episode, metrics over time, a metric against N, training curves;
* ``sizes``: size sweeps on ``barswarm_env.sizing.sized_kwargs`` (and ``--merge`` of several);
* ``field_sweep``: degradation curves over one config field (``--sweep FIELD=v1,v2``);
* ``contact_log``: every contact of one episode (``python -m baselines.evaluation.contact_log``).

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
