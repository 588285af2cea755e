"""Field sweeps (degradation curves): the same policies and seeds over several values of one config field.

``barswarm-eval --sweep sensing_position_noise=0,0.01,0.02`` runs, for every value v
of the field, exactly the evaluation that ``barswarm-eval --env FIELD=v`` would run
(or, with ``--sizes``, ``barswarm-eval --sizes ... --env FIELD=v``): the same
configs, seeds, rollout (``rollout.evaluate``), metric records (``metrics``) and
statistic (``aggregate.mean_ci``). This module only plans the values and writes:

* ``sweep_field.json``: the field, its values, the metadata, every episode's record
  (with the field's value under the field's name), and the aggregate of every
  (value, N, policy) under ``"<value>/<N>/<policy>"`` (the value as JSON text);
* ``sweep_field.csv``: one row per (value, N, policy, seed), the field first;
* ``sweep_field.md``: one row per (value, N, policy), every cell ``writers.format_stat``;
* ``sweep_field_<metric>.png``: ``PLOTTED`` metrics (those the rows carry) against the
  field's value, a line per policy (and per N), the mean and its 95 % interval.

Any ``BarSwarmConfig`` field can be swept; every value is checked by building its
config (``make_config``) and every policy on it before anything runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from barswarm_env import make_config
from barswarm_env.construction import keyword_names

from .aggregate import aggregate
from .metrics import KEYS, metric_keys
from .plots import COUNTS, pyplot
from .sizes import size_config
from .writers import _markdown, format_stat, write_csv, write_json

#: What a field sweep writes (patterns, for ``--overwrite``).
FIELD_SWEEP_FILES = (r"sweep_field\.(json|csv|md)", r"sweep_field_.+\.png")
#: Metrics drawn against the field's value, when the rows carry them.
PLOTTED = ("collisions", "j_reduction", "time_to_aggregate", "safety_rate")


def config_fields() -> tuple[str, ...]:
    return keyword_names()  # the config's fields and the scenarios' parameters


def parse_sweep(text: str) -> tuple[str, list]:
    """``"FIELD=v1,v2"`` -> ``(FIELD, [v1, v2])``, each value parsed as JSON when it can be (like ``--env``).

    Refuses a missing ``=``, a field that is not a ``BarSwarmConfig`` field, no value
    and repeated values (ValueError naming the text and what is allowed).
    """
    field, sep, raw = text.partition("=")
    field = field.strip()
    if not sep or not field:
        raise ValueError(f"--sweep {text!r} is invalid: expected FIELD=V1,V2,..., e.g. --sweep observation_delay=0,1,2")
    if field not in config_fields():
        raise ValueError(f"--sweep {text!r}: {field!r} is not a config field (see barswarm_env/config.py)")
    values = []
    for part in raw.split(","):
        part = part.strip()
        if not part:
            raise ValueError(f"--sweep {text!r} has an empty value: expected FIELD=V1,V2,...")
        try:
            values.append(json.loads(part))
        except json.JSONDecodeError:
            values.append(part)
    keys = [json.dumps(v) for v in values]
    if len(set(keys)) < len(keys):
        raise ValueError(f"--sweep {text!r} repeats a value: each value once")
    return field, values


def value_key(value) -> str:
    """The value as text in file keys and tables (JSON: ``0.01``, ``true``, ``"ring"``)."""
    return json.dumps(value)


def plan_field(field: str, values, entries, sizes, kwargs: dict):
    """``[(value, plan)]``: per value the ``rollout.evaluate`` plan of that value.

    Without ``sizes`` (None) the plan is one ``make_config(**kwargs, FIELD=value)``;
    with ``sizes``, ``sizes.size_config(n, {}, {**kwargs, FIELD: value})`` per size.
    Every config is built and every entry built on it once, so a bad value or a policy
    that cannot act fails here (ValueError / TypeError naming the field and the value).
    """
    from barswarm_env import barswarm_v0

    planned = []
    for value in values:
        over = {**kwargs, field: value}
        try:
            configs = [make_config(**over)] if sizes is None else [size_config(n, {}, over) for n in sizes]
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"--sweep {field}={value_key(value)}: {exc}") from None
        for config in configs:
            probe = barswarm_v0.parallel_env(config=config)
            for e in entries:
                e.build(probe, 0)
            probe.close()
        planned.append((value, [(config, list(entries)) for config in configs]))
    return planned


def tag_rows(field: str, planned, seeds, rows) -> list[dict]:
    """``rows`` of ``evaluate`` over the concatenated plans (plan, entry, seed order), each with its value first."""
    values = [value for value, plan in planned for _, entries in plan for _ in entries for _ in seeds]
    return [{field: value, **row} for value, row in zip(values, rows)]


def _without(field: str, rows) -> list[dict]:
    return [{k: v for k, v in r.items() if k != field} for r in rows]


def field_stats(field: str, rows) -> dict:
    """``{(value key, N, policy): {metric: mean_ci}}`` (``aggregate.aggregate`` per value)."""
    by_value: dict[str, list[dict]] = {}
    for r in rows:
        by_value.setdefault(value_key(r[field]), []).append(r)
    return {
        (v, n, p): s
        for v, members in by_value.items()
        for (n, p), s in aggregate(_without(field, members), ("n_bars", "policy")).items()
    }


def field_table(field: str, rows) -> str:
    """Markdown table of a field sweep: a row per (value, N, policy), a column per metric."""
    keys = metric_keys(_without(field, rows))
    table = [[field, "N", "policy", "episodes", *keys]]
    for (v, n, p), s in field_stats(field, rows).items():
        table.append([v, str(n), p, str(next(iter(s.values()))["episodes"]), *(format_stat(s[k]) for k in keys)])
    return _markdown(table, pad=False)


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)


def plot_against_field(field: str, values, stats: dict, metric: str, path: Path) -> Path:
    """``metric`` against the field's value, a line per (policy, N): mean and 95 % interval as error bars."""
    import numpy as np

    plt = pyplot()
    keys = [value_key(v) for v in values]
    numeric = _numeric(values)
    x_of = dict(zip(keys, values if numeric else range(len(values))))
    sizes = sorted({n for _, n, _ in stats})
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for n, name in dict.fromkeys((n, p) for _, n, p in stats):
        present = [k for k in keys if (k, n, name) in stats]
        s = [stats[(k, n, name)][metric] for k in present]
        x = np.array([x_of[k] for k in present], dtype=float)
        mean = np.array([e["mean"] for e in s])
        low = np.array([e["ci_low"] for e in s])
        high = np.array([e["ci_high"] for e in s])
        drawn = np.isfinite(mean)
        bars = np.isfinite(low) & np.isfinite(high)  # one episode, or none finite: the point alone
        low, high = np.where(bars, mean - low, 0.0), np.where(bars, high - mean, 0.0)
        label = name if len(sizes) == 1 else f"{name}, N = {n}"
        ax.errorbar(x[drawn], mean[drawn], yerr=(low[drawn], high[drawn]), marker="o", capsize=3, label=label)
    if not numeric:
        ax.set_xticks(range(len(keys)), keys)
    if metric in COUNTS:
        ax.set_yscale("symlog", linthresh=1.0)  # 0 stays visible next to thousands
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel(field)
    ax.set_ylabel(f"{metric} (mean, 95 % interval)")
    ax.set_title(f"{metric}, N = {', '.join(str(n) for n in sizes)}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_field_sweep(field: str, values, rows, out: Path, meta: dict) -> list[Path]:
    """sweep_field.json, .csv, .md and the plots (see the module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    stats = field_stats(field, rows)
    data = {
        **meta,
        "field": field,
        "values": list(values),
        "episodes": rows,
        "aggregate": {f"{v}/{n}/{p}": s for (v, n, p), s in stats.items()},
    }
    keys = metric_keys(_without(field, rows))
    written = [write_json(out / "sweep_field.json", data)]
    written.append(write_csv(out / "sweep_field.csv", rows, [field, *KEYS, *keys]))
    (out / "sweep_field.md").write_text((field_table(field, rows) if rows else "no episode finished") + "\n")
    written.append(out / "sweep_field.md")
    if rows:
        written += [
            plot_against_field(field, values, stats, k, out / f"sweep_field_{k}.png") for k in PLOTTED if k in keys
        ]
    return written
