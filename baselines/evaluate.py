"""Scripted evaluation: the project's main job (``python -m baselines.evaluate``, ``barswarm-eval``).

Runs the expert and the other baselines on the paper's 10-bar setting over
several seeds, prints a table (policy x metric, mean and spread over episodes)
and, with ``--out DIR``, writes ``summary.json``, ``summary.csv``, Fig. 1-style
plots per policy, a comparison plot and, with ``--gif``, an animation.

``--out`` must be new or empty (``--overwrite`` replaces only the files listed in
``RESULT_FILES``). Each finished episode is appended to ``episodes.jsonl`` as it ends;
if a later episode fails, the summary of the finished ones is still written (marked
``"complete": false``) and the error is one line on stderr, exit status 2, like every
command-line error.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from barswarm_env import barswarm_v0
from barswarm_env.metrics import cohesion_bound

from .cli import OneLineParser, check_seed, fail, parse_env_overrides, results_dir
from .policies import DEFAULT_POLICIES, POLICIES, make_policy
from .rollout import run_episode, summary_keys

PROG = "barswarm-eval"
EPISODES_NAME = "episodes.jsonl"
#: What the evaluation writes into --out (patterns; --overwrite removes only these).
RESULT_FILES = (r"summary\.(json|csv|md)", r"episodes\.jsonl", r"fig1_.+\.png", r"comparison\.png", r"episode_.+\.gif")


class EpisodeError(RuntimeError):
    """An episode failed; ``results`` holds the episodes that finished before it."""

    def __init__(self, policy: str, seed: int, cause: Exception, results: dict):
        super().__init__(f"episode of policy {policy!r} from seed {seed} failed: {type(cause).__name__}: {cause}")
        self.results = results


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument(
        "--policies",
        default=",".join(DEFAULT_POLICIES),
        help=f"comma-separated, from: {', '.join(POLICIES)} (default: %(default)s)",
    )
    p.add_argument("--episodes", type=int, default=5, help="episodes (seeds) per policy (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1000, help="first seed; episode k uses seed + k (default: %(default)s)")
    p.add_argument("--scenario", default="paper_simulation", help="scenario preset (default: %(default)s)")
    p.add_argument("--n-bars", type=int, default=None, help="override the scenario's number of bars")
    p.add_argument("--topology", default=None, help="complete | ring | random | proximity")
    p.add_argument("--consensus", default=None, help="paper | nematic | none")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="any config field, repeatable")
    p.add_argument("--out", type=Path, default=None, help="write summary.json, summary.csv and plots here")
    p.add_argument("--overwrite", action="store_true", help="replace the results in a non-empty --out")
    p.add_argument("--gif", action="store_true", help="with --out: animate the first episode of the first policy")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--sizes", default=None, help="size sweep, e.g. 3,10,30,100 (see baselines.size_sweep)")
    return p


def env_kwargs(args) -> dict:
    kwargs = {"scenario": args.scenario, **parse_env_overrides(args.env)}
    for key in ("n_bars", "topology", "consensus"):
        if getattr(args, key) is not None:
            kwargs[key] = getattr(args, key)
    return kwargs


def evaluate(policies, episodes: int, seed: int, kwargs: dict, progress: bool = True, gif_policy=None, log=None):
    """Run every policy on the same seeds; return {policy: [EpisodeRecord, ...]}.

    ``log(name, record)`` is called as each episode ends; a failing episode raises
    ``EpisodeError`` carrying the finished ones.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=len(policies) * episodes, desc="episodes", disable=not progress, file=sys.stderr)
    results = {}
    for name in policies:
        env = barswarm_v0.parallel_env(render_mode="rgb_array" if name == gif_policy else None, **kwargs)
        records = results[name] = []
        for k in range(episodes):
            bar.set_postfix(policy=name)
            try:
                policy = make_policy(name, env, seed + k)
                render_every = 5 if (name == gif_policy and k == 0) else 0
                records.append(run_episode(env, policy, seed + k, render_every=render_every))
            except Exception as exc:
                bar.close()
                env.close()
                raise EpisodeError(name, seed + k, exc, {n: r for n, r in results.items() if r}) from exc
            if log is not None:
                log(name, records[-1])
            bar.update()
        env.close()
    bar.close()
    return results


def episode_logger(path: Path):
    """``log(name, record)`` appending one JSON line per finished episode to ``path``."""

    def log(name, record):
        with path.open("a") as fh:
            fh.write(json.dumps({"policy": name, "seed": record.seed, **record.summary}) + "\n")

    return log


def aggregate(records) -> dict:
    out = {}
    for key in summary_keys(records):
        values = np.array([r.summary[key] for r in records], dtype=float)
        finite = values[np.isfinite(values)]
        out[key] = {
            "mean": float(values.mean()) if len(finite) == len(values) else float("inf"),
            "std": float(finite.std()) if len(finite) else float("nan"),
            "min": float(values.min()),
            "max": float(values.max()),
        }
    return out


def format_table(results, markdown: bool = False) -> str:
    """Metric x policy table of mean ± std over episodes (markdown when asked)."""
    aggs = {name: aggregate(records) for name, records in results.items()}
    rows = [["metric", *results]]
    for key in summary_keys([r for records in results.values() for r in records]):
        rows.append([key, *(f"{aggs[n][key]['mean']:.3g} ± {aggs[n][key]['std']:.2g}" for n in results)])
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    sep = " | "
    lines = [sep.join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows]
    rule = "-|-".join("-" * w for w in widths)
    if markdown:
        lines = [f"| {line} |" for line in lines]
        rule = f"|-{rule}-|"
    lines.insert(1, rule)
    return "\n".join(lines)


def write_summary(results, out: Path, config, error: str | None = None) -> list[Path]:
    """summary.json, summary.csv and summary.md of the finished episodes (``error``: the run stopped early)."""
    out.mkdir(parents=True, exist_ok=True)
    summary = {
        "env": config.to_dict(),
        "complete": error is None,
        "policies": {
            name: {"episodes": [{"seed": r.seed, **r.summary} for r in recs], "aggregate": aggregate(recs)}
            for name, recs in results.items()
        },
    }
    if error is not None:
        summary["error"] = error
    written = [out / "summary.json", out / "summary.csv", out / "summary.md"]
    written[0].write_text(json.dumps(summary, indent=2))
    with written[1].open("w", newline="") as fh:
        w = csv.writer(fh)
        keys = summary_keys([r for recs in results.values() for r in recs])
        w.writerow(["policy", "seed", *keys])
        for name, recs in results.items():
            for r in recs:
                w.writerow([name, r.seed, *(r.summary[k] for k in keys)])
    written[2].write_text(format_table(results, markdown=True) + "\n")
    return written


def write_outputs(results, out: Path, kwargs: dict, config) -> list[Path]:
    from .plots import plot_comparison, plot_episode

    written = write_summary(results, out, config)
    bound = cohesion_bound(config.n_bars, config)
    for name, recs in results.items():
        title = f"{name}, {config.n_bars} bars ({config.embodiment}), seed {recs[0].seed}"
        two_h = 2.0 * config.half_lengths
        written.append(plot_episode(recs[0], bound, title, out / f"fig1_{name}.png", two_h))
    written.append(plot_comparison(results, out / "comparison.png"))
    return written


def write_gif(frames, path: Path, fps: int) -> Path:
    import imageio.v2 as imageio

    imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    return path


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.sizes is not None:
        from .size_sweep import run_from_args

        return run_from_args(args)
    try:
        policies = [p.strip() for p in args.policies.split(",") if p.strip()]
        if not policies:
            raise ValueError(f"--policies {args.policies!r} names no policy: choose from {', '.join(POLICIES)}")
        for name in policies:
            if name not in POLICIES:
                raise ValueError(f"unknown policy {name!r}: choose from {', '.join(POLICIES)}")
        if args.episodes < 1:
            raise ValueError(f"--episodes={args.episodes} is invalid: must be >= 1")
        check_seed(args.seed)
        if args.gif and not args.out:
            raise ValueError("--gif needs --out DIR (the animation is written there)")
        kwargs = env_kwargs(args)
        probe = barswarm_v0.parallel_env(**kwargs)
        config = probe.config
        for name in policies:  # build each once, so a policy that does not fit fails here, in one line
            make_policy(name, probe, args.seed)
        if args.out:  # last: nothing is removed unless everything else is fine
            results_dir(args.out, args.overwrite, RESULT_FILES)
    except (ValueError, TypeError, OSError) as exc:
        return fail(PROG, exc)
    gif_policy = policies[0] if args.gif else None
    log = None
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        log = episode_logger(args.out / EPISODES_NAME)
    try:
        results = evaluate(policies, args.episodes, args.seed, kwargs, not args.no_progress, gif_policy, log)
    except EpisodeError as exc:
        done = sum(len(r) for r in exc.results.values())
        where = "; no episode finished" if not done else ""
        if args.out:
            write_summary(exc.results, args.out, config, error=str(exc))
            if done:
                where = f"; the {done} finished episodes are in {args.out / EPISODES_NAME} and {args.out}/summary.json"
        return fail(PROG, f"{exc}{where}")
    print(
        f"{config.n_bars} bars, scenario {config.scenario}, topology {config.topology}, "
        f"consensus {config.consensus}, {args.episodes} episodes x {config.max_cycles} steps, seeds from {args.seed}"
    )
    print(format_table(results))
    if args.out:
        written = write_outputs(results, args.out, kwargs, config)
        if gif_policy:
            frames = results[gif_policy][0].frames
            written.append(write_gif(frames, args.out / f"episode_{gif_policy}.gif", 20))
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
