"""Evaluation files: JSON, CSV and JSON-lines of metric records, and the markdown tables.

* ``write_json`` / ``read_json``: any summary dict (inf and nan are written as
  ``Infinity`` / ``NaN``, which Python's ``json`` reads back);
* ``write_csv`` / ``read_csv``: one row per episode, the record's fields as columns;
  ``read_csv`` turns numbers back into floats (``seed`` and ``n_bars`` into ints);
* ``episode_logger``: appends each finished episode's record to a JSON-lines file;
* ``metric_table``: metric x policy, and ``size_table``: one row per (N, policy),
  every cell ``format_stat`` of ``aggregate.mean_ci``: ``mean [ci_low, ci_high]``,
  followed by ``(n=k)`` when only k of the group's episodes had a finite value;
* ``write_summary``: ``summary.json``, ``.csv`` and ``.md`` of one setting, and
  ``write_outputs``: those and the plots of one setting (``barswarm-eval``, ``training.compare``).
"""

from __future__ import annotations

import csv
import json
import math
from functools import partial
from pathlib import Path

from .aggregate import aggregate
from .metrics import KEYS, complete, metric_keys

#: Fields ``read_csv`` parses as ints.
INT_FIELDS = ("n_bars", "seed")


def write_json(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def read_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def write_csv(path: Path, rows, columns=None) -> Path:
    """``rows`` (dicts) as CSV; ``columns`` default to ``KEYS`` then the metrics every row has (``complete``)."""
    rows = complete(rows)
    columns = list(columns) if columns is not None else [*KEYS, *metric_keys(rows)]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([r[c] for c in columns])
    return path


def append_csv(path: Path, columns, values) -> None:
    """Append one row (``values`` in ``columns`` order), writing the header first if the file is new."""
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(columns)
        w.writerow(values)


def _parse(field: str, text: str):
    if field in INT_FIELDS:
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV written by ``write_csv`` (or ``append_csv``), numbers as floats, ``INT_FIELDS`` as ints."""
    with Path(path).open(newline="") as fh:
        return [{k: _parse(k, v) for k, v in row.items()} for row in csv.DictReader(fh)]


def episode_logger(path: Path):
    """``log(episode)`` appending one JSON line (the episode's record) per finished episode to ``path``."""

    def log(episode):
        with path.open("a") as fh:
            fh.write(json.dumps(episode.row) + "\n")

    return log


def _num(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.3g}"


def format_stat(s: dict) -> str:
    """``mean [ci_low, ci_high]`` (no interval if it is nan), ``(n=k)`` if only k of the episodes were finite."""
    text = _num(s["mean"])
    if math.isfinite(s["ci_low"]):
        text += f" [{_num(s['ci_low'])}, {_num(s['ci_high'])}]"
    if s["n"] < s["episodes"]:
        text += f" (n={s['n']})"
    return text


def _markdown(rows: list[list[str]], pad: bool = True) -> str:
    """Rows of cells as a markdown table (``pad``: columns aligned for reading as text)."""
    widths = [max(len(r[c]) for r in rows) if pad else 0 for c in range(len(rows[0]))]
    lines = ["| " + " | ".join(cell.ljust(w) for cell, w in zip(row, widths)) + " |" for row in rows]
    lines.insert(1, "|" + "|".join("-" * max(w + 2, 3) for w in widths) + "|")
    return "\n".join(lines)


def metric_table(rows) -> str:
    """Markdown table of one size: a row per metric, a column per policy."""
    rows = complete(rows)
    stats = aggregate(rows, ("policy",))
    names = [g[0] for g in stats]
    table = [["metric", *names]]
    table += [[k, *(format_stat(stats[(n,)][k]) for n in names)] for k in metric_keys(rows)]
    return _markdown(table)


def size_table(rows, skipped=(), policies=None) -> str:
    """Markdown table of a size sweep: a row per (N, policy), a column per metric.

    ``skipped``: ``{"n_bars", "policy", "reason"}`` of pairs that did not run: a row
    ``not run`` each, and their reasons as a list below the table. Within a size the
    rows follow ``policies`` (default: first-seen order of the rows, then the skipped).
    """
    rows = complete(rows)
    keys = metric_keys(rows)
    stats = aggregate(rows, ("n_bars", "policy"))
    table = [["N", "policy", "episodes", *keys]]
    cells = {g: [str(next(iter(s.values()))["episodes"]), *(format_stat(s[k]) for k in keys)] for g, s in stats.items()}
    for s in skipped:
        cells[(s["n_bars"], s["policy"])] = ["0 (not run)", *("-" for _ in keys)]
    order = list(dict.fromkeys([*(policies or ()), *(p for _, p in cells)]))
    for g in sorted(cells, key=lambda g: (g[0], order.index(g[1]))):
        table.append([str(g[0]), g[1], *cells[g]])
    notes = [f"- not run: N = {s['n_bars']}, {s['policy']}: {s['reason']}" for s in skipped]
    return "\n".join([_markdown(table, pad=False), *([""] + notes if notes else [])])


def write_summary(out: Path, rows, meta: dict, error: str | None = None) -> list[Path]:
    """``summary.json``, ``summary.csv`` and ``summary.md`` of one size's episodes (``error``: the run stopped early).

    ``summary.json``: ``meta``, ``complete``, and per policy its episodes' records and
    the aggregate of every metric (``aggregate.mean_ci``); ``error`` if given.
    """
    out.mkdir(parents=True, exist_ok=True)
    stats = aggregate(rows, ("policy",))
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["policy"], []).append(r)
    summary = {
        **meta,
        "complete": error is None,
        "policies": {name: {"episodes": recs, "aggregate": stats[(name,)]} for name, recs in groups.items()},
    }
    if error is not None:
        summary["error"] = error
    written = [write_json(out / "summary.json", summary), write_csv(out / "summary.csv", rows)]
    (out / "summary.md").write_text((metric_table(rows) if rows else "no episode finished") + "\n")
    return [*written, out / "summary.md"]


def write_outputs(episodes, out: Path, meta: dict, over_time: str, fig1_config=None, workers: int = 1) -> list[Path]:
    """The files of one setting's ``episodes`` (``rollout.Episode``, records kept) in ``out``.

    ``write_summary`` (with ``meta``), the metrics over an episode (``plots.plot_over_time``, a
    line per policy) as ``out / over_time`` and, with ``fig1_config`` (the episodes' config), a
    Fig. 1 plot of each policy's first episode, ``fig1_<policy>.png``. ``barswarm-eval`` and
    ``training.compare`` both write through it. ``workers`` > 1: the figures are drawn in that many
    forked processes (``workers.in_order``), the same files.
    """
    from barswarm_env.metrics import cohesion_bound

    from .plots import plot_episode, plot_over_time, pyplot
    from .rollout import by_policy
    from .workers import in_order

    written = write_summary(out, [e.row for e in episodes], meta)
    records = {name: [e.record for e in eps] for name, eps in by_policy(episodes).items()}
    figures = []
    if fig1_config is not None:
        config = fig1_config
        bound = cohesion_bound(config.n_bars, config)
        for name, recs in records.items():
            title = f"{name}, {config.n_bars} bars ({config.embodiment}), seed {recs[0].seed}"
            path = out / f"fig1_{name}.png"
            figures.append(partial(plot_episode, recs[0], bound, title, path, 2.0 * config.half_lengths))
    figures.append(partial(plot_over_time, records, out / over_time))
    pyplot()  # matplotlib imported before the workers fork: they inherit it instead of importing it each
    return [*written, *in_order(figures, workers)]
