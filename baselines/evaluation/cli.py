"""``barswarm-eval`` (``python -m baselines.evaluate``): the project's main job, in three modes.

* one setting (``run_setting``): the expert and the other baselines on the paper's 10-bar
  setting (or ``--scenario``, ``--n-bars``, ``--env``) over several seeds; prints a table
  (metric x policy, mean and 95 % confidence interval over episodes) and, with ``--out DIR``,
  writes ``summary.json``, ``summary.csv``, ``summary.md``, a Fig. 1-style plot per policy,
  a comparison plot and, with ``--gif``, an animation;
* ``--sizes 3,10,30`` (``run_sizes``): the same at several swarm sizes, each on
  ``barswarm_env.sizing.sized_kwargs(N)`` of the scenario (``sizes``: ``sweep.json``, ...);
* ``--sweep FIELD=v1,v2,...`` (``run_field``): degradation curves over one config field,
  each value the run that ``--env FIELD=v`` would make, with ``--sizes`` at each size
  (``field_sweep``: ``sweep_field.json``, ...).

Every mode checks every option (configs and policies built) before ``--out`` is touched;
``--out`` must be new or empty (``--overwrite`` replaces only ``options.RESULT_FILES``). Each
finished episode is appended to ``episodes.jsonl`` as it ends; if a later episode fails, the
files of the finished ones are still written (marked ``"complete": false``) and the error is
one line on stderr, exit status 2, like every command-line error. ``--workers K`` (default 2, 1 on one CPU; every
mode) runs each policy's episodes, and one setting's figures, in K forked processes (``workers``): the
same results and files as ``--workers 1``.
"""

from __future__ import annotations

from pathlib import Path

from barswarm_env import barswarm_v0
from barswarm_env.overrides import parse_env_overrides
from baselines.policies import DEFAULT_POLICIES, make_policy

from .command_line import fail
from .field_sweep import field_table, parse_sweep, plan_field, tag_rows, value_key, write_field_sweep
from .options import (
    EPISODES_NAME,
    GIF_FPS,
    PROG,
    RESULT_FILES,
    build_parser,
    check_run_options,
    env_kwargs,
    parse_policies,
)
from .out_dirs import results_dir
from .rollout import Episode, EpisodeError, check_plan_fits, evaluate, named_entry
from .sizes import plan_sizes, write_sweep
from .workers import check_workers
from .writers import episode_logger, metric_table, size_table, write_outputs, write_summary

#: Policies of a size sweep when ``--policies`` is left at the evaluation's default.
SWEEP_POLICIES = ("expert", "expert_bare", "point_mass")
#: Fields set by a flag of their own (``--n-bars``, ``--topology``, ``--consensus``): a field sweep refuses them twice.
FLAG_FIELDS = ("n_bars", "topology", "consensus")


def main(argv=None) -> int:
    """``barswarm-eval``: parse, run the mode the arguments choose; exit status (2: a one-line error)."""
    args = build_parser().parse_args(argv)
    if args.sweep is not None:
        return run_field(args)
    if args.sizes is not None:
        return run_sizes(args)
    return run_setting(args)


def _open_log(out: Path | None):
    """``log(episode)`` appending to ``out/episodes.jsonl`` (the folder made now), or None without ``--out``."""
    if not out:
        return None
    out.mkdir(parents=True, exist_ok=True)
    return episode_logger(out / EPISODES_NAME)


def write_gif(frames, path: Path, fps: int) -> Path:
    import imageio.v2 as imageio

    imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    return path


# --------------------------------------------------------------- one setting
def run_setting(args) -> int:
    """One setting: validate, run every policy on the same seeds, print the table, write the files."""
    try:
        policies = parse_policies(args.policies, args.shield)
        check_run_options(args)
        check_workers(args.workers)
        if args.gif and not args.out:
            raise ValueError("--gif needs --out DIR (the animation is written there)")
        probe = barswarm_v0.parallel_env(**env_kwargs(args))
        config = probe.config
        for name in policies:  # build each once, so a policy that does not fit fails here, in one line
            make_policy(name, probe, args.seed)
        plan = [(config, [named_entry(name) for name in policies])]
        check_plan_fits(plan, args.workers)
        if args.out:  # last: nothing is removed unless everything else is fine
            results_dir(args.out, args.overwrite, RESULT_FILES)
    except (ValueError, TypeError, OSError) as exc:
        return fail(PROG, exc)
    gif_policy = policies[0] if args.gif else None
    log = _open_log(args.out)
    seeds = range(args.seed, args.seed + args.episodes)
    try:
        episodes = evaluate(plan, seeds, not args.no_progress, log, gif_policy, workers=args.workers)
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
        meta = {"env": config.to_dict()}
        written = write_outputs(episodes, args.out, meta, "comparison.png", fig1_config=config, workers=args.workers)
        if gif_policy:
            written.append(write_gif(episodes[0].record.frames, args.out / f"episode_{gif_policy}.gif", GIF_FPS))
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


# ---------------------------------------------------------------- --sizes
def run_sizes(args) -> int:
    """``--sizes``: validate, run every policy at every size on the same seeds, print the table, write the files."""
    try:
        overrides = env_kwargs(args)  # --scenario (and --env scenario=...) is kept: the sweep scales that scenario
        sizes = check_run_options(args)
        check_workers(args.workers)
        if args.n_bars is not None or "n_bars" in overrides:
            raise ValueError("--n-bars and --sizes are exclusive (so is --env n_bars=...): --sizes sets the bar count")
        default = args.policies == ",".join(DEFAULT_POLICIES)
        policies = parse_policies(",".join(SWEEP_POLICIES) if default else args.policies, args.shield)
        # builds every env and policy once, so a bad override fails here, in one line
        plan, _ = plan_sizes(sizes, [named_entry(p) for p in policies], {}, overrides)
        check_plan_fits(plan, args.workers)
        if args.out:  # last: nothing is removed unless everything else is fine
            results_dir(args.out, args.overwrite, RESULT_FILES)
    except (ValueError, TypeError, OSError) as exc:
        return fail(PROG, exc)
    seeds = list(range(args.seed, args.seed + args.episodes))
    meta = {"sizes": sizes, "policies": policies, "seeds": seeds, "overrides": overrides}
    meta["env"] = {config.n_bars: config.to_dict() for config, _ in plan}
    log = _open_log(args.out)
    try:
        episodes = evaluate(plan, seeds, not args.no_progress, log, keep_records=False, workers=args.workers)
        rows = [e.row for e in episodes]
    except EpisodeError as exc:
        if args.out:
            write_sweep([e.row for e in exc.episodes], args.out, {**meta, "complete": False, "error": str(exc)})
        return fail(PROG, f"{exc}; {len(exc.episodes)} episodes finished" + (f", in {args.out}" if args.out else ""))
    print(f"sizes {sizes}, policies {policies}, seeds {seeds[0]}..{seeds[-1]}, overrides {overrides}")
    print(size_table(rows, policies=policies))
    if args.out:
        written = write_sweep(rows, args.out, {**meta, "complete": True})
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


# ---------------------------------------------------------------- --sweep
def _check_field(args):
    """``(field, values, policies, sizes, kwargs, planned)`` of valid arguments; ValueError / TypeError otherwise."""
    field, values = parse_sweep(args.sweep)
    policies = parse_policies(args.policies)
    sizes = check_run_options(args)
    check_workers(args.workers)
    if args.gif:
        raise ValueError("--gif and --sweep are exclusive: a sweep writes no animation")
    if field in parse_env_overrides(args.env):
        raise ValueError(f"--sweep {field}=... and --env {field}=... both set {field}: give it once")
    if field in FLAG_FIELDS and getattr(args, field) is not None:
        raise ValueError(f"--sweep {field}=... and --{field.replace('_', '-')} both set {field}: give it once")
    kwargs = env_kwargs(args)
    if sizes is not None:
        if args.n_bars is not None or field == "n_bars":
            raise ValueError("--sizes sets the number of bars: no --n-bars and no --sweep n_bars with it")
        kwargs = {k: v for k, v in kwargs.items() if k not in ("scenario", "n_bars")}  # as the size sweep
    planned = plan_field(field, values, [named_entry(p) for p in policies], sizes, kwargs)
    return field, values, policies, sizes, kwargs, planned


def run_field(args) -> int:
    """``--sweep FIELD=...``: validate, run every value (at every size), print the table, write the files."""
    try:
        field, values, policies, sizes, kwargs, planned = _check_field(args)
        check_plan_fits([item for _, p in planned for item in p], args.workers)
        if args.out:  # last: nothing is removed unless everything else is fine
            results_dir(args.out, args.overwrite, RESULT_FILES)
    except (ValueError, TypeError, OSError) as exc:
        return fail(PROG, exc)
    seeds = list(range(args.seed, args.seed + args.episodes))
    meta = {"sizes": sizes, "policies": policies, "seeds": seeds, "overrides": kwargs}
    meta["env"] = {f"{value_key(v)}/{c.n_bars}": c.to_dict() for v, plan in planned for c, _ in plan}
    write_line, log = _open_log(args.out), None
    if write_line is not None:
        order = iter(value for value, p in planned for _, entries in p for _ in entries for _ in seeds)

        def log(episode):  # the JSON line carries the field's value, as the other files do
            write_line(Episode({field: next(order), **episode.row}))

    plan = [item for _, p in planned for item in p]
    try:
        episodes = evaluate(plan, seeds, not args.no_progress, log, keep_records=False, workers=args.workers)
        rows = [e.row for e in episodes]
    except EpisodeError as exc:
        done = tag_rows(field, planned, seeds, [e.row for e in exc.episodes])
        if args.out:
            write_field_sweep(field, values, done, args.out, {**meta, "complete": False, "error": str(exc)})
        return fail(PROG, f"{exc}; {len(done)} episodes finished" + (f", in {args.out}" if args.out else ""))
    rows = tag_rows(field, planned, seeds, rows)
    print(f"sweep {field} over {values}, sizes {sizes}, policies {policies}, seeds {seeds[0]}..{seeds[-1]}")
    print(field_table(field, rows))
    if args.out:
        written = write_field_sweep(field, values, rows, args.out, {**meta, "complete": True})
        print("wrote " + ", ".join(str(p) for p in written))
    return 0
