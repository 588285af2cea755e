"""Scripted evaluation: the project's main job (``python -m baselines.evaluate``, ``barswarm-eval``).

Runs the expert and the other baselines on the paper's 10-bar setting over
several seeds, prints a table (metric x policy, mean and 95 % confidence interval
over episodes, ``baselines.evaluation``) and, with ``--out DIR``, writes
``summary.json``, ``summary.csv``, ``summary.md``, Fig. 1-style plots per policy,
a comparison plot and, with ``--gif``, an animation. ``--sizes`` runs a size
sweep instead (``baselines.size_sweep``), ``--sweep FIELD=v1,v2,...`` degradation curves
over one config field (``baselines.field_sweep``, with ``--sizes`` at each size).

``--out`` must be new or empty (``--overwrite`` replaces only the files listed in
``RESULT_FILES``). Each finished episode is appended to ``episodes.jsonl`` as it ends;
if a later episode fails, the summary of the finished ones is still written (marked
``"complete": false``) and the error is one line on stderr, exit status 2, like every
command-line error.
"""

from __future__ import annotations

import sys
from pathlib import Path

from barswarm_env import barswarm_v0
from barswarm_env.metrics import cohesion_bound
from baselines.policies import make_policy

from .command_line import fail, results_dir
from .eval_args import EPISODES_NAME, GIF_FPS, PROG, RESULT_FILES, build_parser, env_kwargs, parse_policies
from .options import check_run_options
from .rollout import EpisodeError, by_policy, evaluate, named_entry
from .size_cli import run_from_args
from .writers import episode_logger, metric_table, write_summary


def write_outputs(episodes, out: Path, config) -> list[Path]:
    """Summary files, a Fig. 1 plot of each policy's first episode and the comparison plot."""
    from .plots import plot_episode, plot_over_time

    written = write_summary(out, [e.row for e in episodes], {"env": config.to_dict()})
    bound = cohesion_bound(config.n_bars, config)
    records = {name: [e.record for e in eps] for name, eps in by_policy(episodes).items()}
    for name, recs in records.items():
        title = f"{name}, {config.n_bars} bars ({config.embodiment}), seed {recs[0].seed}"
        written.append(plot_episode(recs[0], bound, title, out / f"fig1_{name}.png", 2.0 * config.half_lengths))
    written.append(plot_over_time(records, out / "comparison.png"))
    return written


def write_gif(frames, path: Path, fps: int) -> Path:
    import imageio.v2 as imageio

    imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    return path


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.sweep is not None:
        from .field_cli import run_from_args as run_field_sweep

        return run_field_sweep(args)
    if args.sizes is not None:
        return run_from_args(args)
    try:
        policies = parse_policies(args.policies, args.shield)
        check_run_options(args)
        if args.gif and not args.out:
            raise ValueError("--gif needs --out DIR (the animation is written there)")
        probe = barswarm_v0.parallel_env(**env_kwargs(args))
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
    seeds = range(args.seed, args.seed + args.episodes)
    plan = [(config, [named_entry(name) for name in policies])]
    try:
        episodes = evaluate(plan, seeds, not args.no_progress, log, gif_policy)
    except EpisodeError as exc:
        done = len(exc.episodes)
        where = "; no episode finished" if not done else ""
        if args.out:
            write_summary(args.out, [e.row for e in exc.episodes], {"env": config.to_dict()}, error=str(exc))
            if done:
                where = f"; the {done} finished episodes are in {args.out / EPISODES_NAME} and {args.out}/summary.json"
        return fail(PROG, f"{exc}{where}")
    print(
        f"{config.n_bars} bars, scenario {config.scenario}, topology {config.topology}, "
        f"consensus {config.consensus}, {args.episodes} episodes x {config.max_cycles} steps, seeds from {args.seed}"
    )
    print(metric_table([e.row for e in episodes]))
    if args.out:
        written = write_outputs(episodes, args.out, config)
        if gif_policy:
            written.append(write_gif(episodes[0].record.frames, args.out / f"episode_{gif_policy}.gif", GIF_FPS))
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
