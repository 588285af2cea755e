"""Learned policies against the expert and the simple baselines on held-out seeds (``python -m training.compare``).

Every policy runs deterministically on the same seeds ``--seed ... --seed + episodes - 1``
(held out: the command refuses seeds that any model's ``config.json`` lists as training
seeds) on the env the first model was trained on (its ``config.json``; ``--env KEY=VALUE``
overrides fields, e.g. ``max_cycles``). Writes to ``--out``:

* ``summary.json``: per policy, every episode's summary and mean, 95 % confidence
  interval (Student t) and n of each metric;
* ``summary.csv``: one row per (policy, seed); ``summary.md``: metric x policy table,
  ``mean [95 % CI]``;
* ``metrics_over_time.png``: J / J(0), diameter, minimum distance, cumulative collisions
  and polar order over an episode, mean over episodes, one line per policy;
* ``training_curves.png``: each model's ``eval_history.csv`` (evaluation metrics against
  training timesteps), when present.

``time_to_aggregate`` is averaged over the episodes that aggregated; ``aggregated`` is
the fraction that did.

``--out`` must be new or empty (``--overwrite`` replaces only ``RESULT_FILES``). Each
finished episode is appended to ``episodes.jsonl`` as it ends; if a later one fails,
the summary of the finished episodes is still written (``"complete": false``). Every
error is one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from barswarm_env import barswarm_v0, make_config
from baselines.cli import OneLineParser, check_seed, fail, parse_env_overrides, results_dir
from baselines.policies import POLICIES, make_policy
from baselines.rollout import run_episode

#: Table rows: (metric, label).
METRICS = (
    ("j_reduction", "J reduction (1 - J_end / J_0)"),
    ("final_diameter", "final diameter (m)"),
    ("min_distance", "min distance (m)"),
    ("collisions", "collision events / episode"),
    ("steps_in_contact", "steps in contact"),
    ("final_polar_order", "final polar order"),
    ("time_to_aggregate", "time to aggregate (s)"),
    ("aggregated", "aggregated (fraction)"),
)

DEFAULT_BASELINES = "expert,point_mass,random,idle"
PROG = "training.compare"
EPISODES_NAME = "episodes.jsonl"
#: What compare writes into --out (patterns; --overwrite removes only these).
RESULT_FILES = (r"summary\.(json|csv|md)", r"episodes\.jsonl", r"metrics_over_time\.png", r"training_curves\.png")

#: Two-sided 95 % Student t quantiles t_{0.975, df} for df = 1 ... 30.
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip


class CompareError(Exception):
    """A user error: printed as one line, exit status 2."""


def t_quantile_975(df: int) -> float:
    """t_{0.975} with ``df`` degrees of freedom (table to 30, Fisher's expansion beyond)."""
    if df < 1:
        return math.nan
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959963984540054
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def mean_ci(values) -> dict:
    """Mean, 95 % t confidence interval and n of the finite values."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
    mean = float(v.mean())
    half = t_quantile_975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return {"mean": mean, "ci_low": mean - half, "ci_high": mean + half, "n": n}


def episode_metrics(record) -> dict:
    s = record.summary
    out = {k: float(s[k]) for k, _ in METRICS if k in s}
    out["aggregated"] = float(math.isfinite(s["time_to_aggregate"]))
    return out


def aggregate(records) -> dict:
    rows = [episode_metrics(r) for r in records]
    return {k: mean_ci([row[k] for row in rows]) for k, _ in METRICS}


# ------------------------------------------------------------------ policies
class Entry:
    """One compared policy: its name, ``build(env, seed) -> policy`` and, for a model, its run."""

    def __init__(self, name: str, build, run_dir: Path | None = None, run_config: dict | None = None):
        self.name, self.build, self.run_dir, self.run_config = name, build, run_dir, run_config


def baseline_entry(name: str) -> Entry:
    return Entry(name, lambda env, seed: make_policy(name, env, seed))


def model_entry(path, name: str | None = None) -> Entry:
    """A trained model (SB3 or RLlib); loaded once per env (deterministic, so the seed does not matter)."""
    from . import policy as loader
    from .benchmarl_policy import is_benchmarl_run
    from .rllib_policy import is_rllib_checkpoint

    if is_rllib_checkpoint(path):
        from . import rllib_policy as loader  # same functions; Ray loads only for an RLlib checkpoint
    elif is_benchmarl_run(path):
        from . import benchmarl_policy as loader  # a BenchMARL export (training.benchmarl_policy)
    try:
        run_dir, model = loader.resolve_model(path)
        run_config = loader.read_run_config(run_dir)
    except (OSError, ValueError) as exc:
        raise CompareError(str(exc)) from None
    cache = {}

    def build(env, seed=0):
        if id(env) not in cache:
            cache.clear()
            cache[id(env)] = loader.load_policy(model, env=env)
        return cache[id(env)]

    return Entry(name or run_dir.name, build, run_dir, run_config)


def model_entries(paths, names) -> list[Entry]:
    entries = [model_entry(p, names[k] if k < len(names) else None) for k, p in enumerate(paths)]
    taken = set()
    for k, e in enumerate(entries):
        if e.name in taken or e.name in POLICIES:
            e.name = f"{e.name}_{k}"
        taken.add(e.name)
    return entries


def training_seed_ranges(run_config: dict) -> list[tuple[int, int]]:
    seeds = run_config.get("training_seeds", {})
    ranges = [tuple(r) for r in seeds.get("rollouts", []) if r]
    if seeds.get("demonstrations"):
        ranges.append(tuple(seeds["demonstrations"]))
    return ranges


def check_held_out(seeds: range, entries) -> None:
    """Refuse evaluation seeds that a model trained on."""
    for e in entries:
        if e.run_config is None:
            continue
        for lo, hi in training_seed_ranges(e.run_config):
            if lo <= seeds[-1] and seeds[0] <= hi:
                raise CompareError(
                    f"seeds {seeds[0]}..{seeds[-1]} overlap the training seeds {lo}..{hi} of model {e.name!r}: "
                    "choose held-out seeds with --seed"
                )


class EpisodeError(RuntimeError):
    """An episode failed; ``results`` holds the episodes that finished before it."""

    def __init__(self, policy: str, seed: int, cause: Exception, results: dict):
        super().__init__(f"episode of {policy!r} from seed {seed} failed: {type(cause).__name__}: {cause}")
        self.results = results


def evaluate(entries, seeds, config, progress: bool = True, log=None) -> dict:
    """{name: [EpisodeRecord, ...]} of every entry on the same seeds.

    ``log(name, record)`` is called as each episode ends; a failing episode raises
    ``EpisodeError`` carrying the finished ones.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=len(entries) * len(seeds), desc="episodes", disable=not progress, file=sys.stderr)
    results = {}
    for e in entries:
        env = barswarm_v0.parallel_env(config=config)
        records = results[e.name] = []
        for s in seeds:
            bar.set_postfix(policy=e.name)
            try:
                records.append(run_episode(env, e.build(env, s), s))
            except Exception as exc:
                bar.close()
                env.close()
                raise EpisodeError(e.name, s, exc, {n: r for n, r in results.items() if r}) from exc
            if log is not None:
                log(e.name, records[-1])
            bar.update()
        env.close()
    bar.close()
    return results


def episode_logger(path: Path):
    """``log(name, record)`` appending one JSON line per finished episode (its metrics) to ``path``."""

    def log(name, record):
        with path.open("a") as fh:
            fh.write(json.dumps({"policy": name, "seed": record.seed, **episode_metrics(record)}) + "\n")

    return log


# ------------------------------------------------------------------- outputs
def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.3g}"


def format_table(aggs: dict) -> str:
    """Markdown table: metric x policy, ``mean [ci_low, ci_high]``."""
    names = list(aggs)
    rows = [["metric", *names]]
    for key, label in METRICS:
        cells = []
        for n in names:
            a = aggs[n][key]
            ci = "" if not math.isfinite(a["ci_low"]) else f" [{_fmt(a['ci_low'])}, {_fmt(a['ci_high'])}]"
            cells.append(f"{_fmt(a['mean'])}{ci}" + (f" (n={a['n']})" if key == "time_to_aggregate" else ""))
        rows.append([label, *cells])
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = ["| " + " | ".join(cell.ljust(w) for cell, w in zip(row, widths)) + " |" for row in rows]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_over_time(results: dict, path: Path) -> Path:
    plt = _pyplot()
    panels = (
        ("J / J(0)", lambda r: r.series["lyapunov"] / r.series["lyapunov"][0], "log"),
        ("diameter (m)", lambda r: r.series["diameter"], "linear"),
        ("min distance (m)", lambda r: r.series["min_distance"], "linear"),
        ("collision events (cumulative)", lambda r: r.series["collisions"], "linear"),
        ("polar order", lambda r: r.series["polar_order"], "linear"),
    )
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8))
    for ax, (label, fn, scale) in zip(axes, panels):
        for name, records in results.items():
            t = records[0].series["time"]
            ax.plot(t, np.mean([fn(r) for r in records], axis=0), label=name)
        ax.set_yscale(scale)
        ax.set_xlabel("time (s)")
        ax.set_title(label)
    axes[0].legend(fontsize=8)
    fig.suptitle("mean over held-out episodes")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def read_history(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def plot_training_curves(entries, path: Path) -> Path | None:
    from .callbacks import HISTORY_NAME

    histories = {}
    for e in entries:
        if e.run_dir is not None and (e.run_dir / HISTORY_NAME).is_file():
            h = read_history(e.run_dir / HISTORY_NAME)
            if h:
                histories[e.name] = h
    if not histories:
        return None
    plt = _pyplot()
    keys = (
        ("j_reduction", "J reduction"),
        ("collisions", "collision events / episode"),
        ("final_diameter", "final diameter (m)"),
        ("final_polar_order", "final polar order"),
    )
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.8))
    for ax, (key, label) in zip(axes, keys):
        for name, h in histories.items():
            order = np.argsort(h["timesteps"], kind="stable")
            ax.plot(h["timesteps"][order], h[key][order], marker=".", label=name)
        ax.set_xlabel("training timesteps")
        ax.set_title(label)
    axes[0].legend(fontsize=8)
    fig.suptitle("evaluation during training (deterministic, held-out seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_summary(results: dict, entries, config, seeds, out: Path, error: str | None = None) -> list[Path]:
    """summary.json, summary.csv and summary.md of the finished episodes (``error``: the run stopped early)."""
    out.mkdir(parents=True, exist_ok=True)
    aggs = {name: aggregate(recs) for name, recs in results.items()}
    models = {e.name: str(e.run_dir) for e in entries if e.run_dir is not None}
    summary = {
        "env": config.to_dict(),
        "seeds": [seeds[0], seeds[-1]],
        "models": models,
        "complete": error is None,
        "policies": {
            name: {"episodes": [{"seed": r.seed, **episode_metrics(r)} for r in recs], "aggregate": aggs[name]}
            for name, recs in results.items()
        },
    }
    if error is not None:
        summary["error"] = error
    written = [out / "summary.json", out / "summary.csv", out / "summary.md"]
    written[0].write_text(json.dumps(summary, indent=2) + "\n")
    keys = [k for k, _ in METRICS]
    with written[1].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", *keys])
        for name, recs in results.items():
            for r in recs:
                m = episode_metrics(r)
                w.writerow([name, r.seed, *(m[k] for k in keys)])
    written[2].write_text(format_table(aggs) + "\n")
    return written


def write_outputs(results: dict, entries, config, seeds, out: Path) -> list[Path]:
    written = write_summary(results, entries, config, seeds, out)
    written.append(plot_over_time(results, out / "metrics_over_time.png"))
    curves = plot_training_curves(entries, out / "training_curves.png")
    if curves:
        written.append(curves)
    return written


# ---------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=f"python -m {PROG}", description=__doc__.splitlines()[0])
    p.add_argument("--models", nargs="*", default=[], metavar="PATH", help="SB3 runs or model.zip files, RLlib runs")
    p.add_argument("--names", nargs="*", default=[], help="labels of the models (default: run directory names)")
    p.add_argument(
        "--baselines",
        default=DEFAULT_BASELINES,
        help="comma-separated baselines.policies names, or 'none' (default: %(default)s)",
    )
    p.add_argument("--episodes", type=int, default=20, help="held-out episodes per policy (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1000, help="first held-out seed (default: %(default)s)")
    p.add_argument("--scenario", default="paper_simulation", help="env without --models (default: %(default)s)")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="override an env config field")
    p.add_argument("--out", type=Path, required=True, help="output directory (new or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace the results in a non-empty --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def prepare(args):
    if args.episodes < 1:
        raise CompareError(f"--episodes={args.episodes} is invalid: must be >= 1")
    try:
        check_seed(args.seed)
    except ValueError as exc:
        raise CompareError(str(exc)) from None
    baselines = [] if args.baselines == "none" else [b.strip() for b in args.baselines.split(",") if b.strip()]
    for b in baselines:
        if b not in POLICIES:
            raise CompareError(f"unknown baseline {b!r}: choose from {', '.join(POLICIES)}")
    entries = model_entries(args.models, args.names)
    if not entries and not baselines:
        raise CompareError("nothing to compare: give --models and/or --baselines")
    try:
        overrides = parse_env_overrides(args.env)
        env_dict = dict(entries[0].run_config["env"]) if entries else {"scenario": args.scenario}
        config = make_config(**{**env_dict, **overrides})
    except (ValueError, TypeError) as exc:
        raise CompareError(str(exc)) from None
    seeds = range(args.seed, args.seed + args.episodes)
    check_held_out(seeds, entries)
    probe = barswarm_v0.parallel_env(config=config)
    for e in entries:
        try:
            e.build(probe, 0)
        except (ValueError, OSError) as exc:  # LayoutMismatchError, a damaged or missing file: one line
            raise CompareError(str(exc)) from None
    entries.extend(baseline_entry(b) for b in baselines)
    try:  # last: nothing is removed unless everything else is fine
        results_dir(args.out, args.overwrite, RESULT_FILES)
    except ValueError as exc:
        raise CompareError(str(exc)) from None
    return entries, config, seeds


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        entries, config, seeds = prepare(args)
    except CompareError as exc:
        return fail(PROG, exc)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        results = evaluate(entries, seeds, config, not args.no_progress, episode_logger(args.out / EPISODES_NAME))
    except EpisodeError as exc:
        done = sum(len(r) for r in exc.results.values())
        write_summary(exc.results, entries, config, seeds, args.out, error=str(exc))
        where = f"the {done} finished episodes are in {args.out / EPISODES_NAME} and {args.out / 'summary.json'}"
        return fail(PROG, f"{exc}; {where if done else 'no episode finished'}")
    written = write_outputs(results, entries, config, seeds, args.out)
    print(
        f"{config.n_bars} bars, scenario {config.scenario}, {len(seeds)} held-out episodes x "
        f"{config.max_cycles} steps, seeds {seeds[0]}..{seeds[-1]}"
    )
    print((args.out / "summary.md").read_text(), end="")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
