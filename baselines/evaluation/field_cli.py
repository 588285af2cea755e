"""Degradation curves: ``barswarm-eval --sweep FIELD=v1,v2,... [--sizes 10,30]`` (the command's third mode).

For every value v the run is the one ``barswarm-eval --env FIELD=v`` (with ``--sizes``:
``barswarm-eval --sizes ... --env FIELD=v``) would make, same seeds; the files and
plots are those of ``baselines.evaluation.field_sweep``. Every option and every value
is checked (configs and policies built) before ``--out`` is touched; an error is one
line on stderr, exit status 2.
"""

from __future__ import annotations

from .command_line import check_seed, fail, parse_env_overrides, results_dir
from .eval_args import EPISODES_NAME, RESULT_FILES, env_kwargs, parse_policies
from .field_sweep import field_table, parse_sweep, plan_field, tag_rows, value_key, write_field_sweep
from .rollout import Episode, EpisodeError, evaluate, named_entry
from .sizes import parse_sizes
from .writers import episode_logger

PROG = "barswarm-eval"
#: Fields set by a flag of their own (``--n-bars``, ``--topology``, ``--consensus``).
FLAG_FIELDS = ("n_bars", "topology", "consensus")


def _check(args):
    """``(field, values, policies, sizes, kwargs, planned)`` of valid arguments; ValueError / TypeError otherwise."""
    field, values = parse_sweep(args.sweep)
    policies = parse_policies(args.policies)
    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} is invalid: must be >= 1")
    check_seed(args.seed)
    if args.gif:
        raise ValueError("--gif and --sweep are exclusive: a sweep writes no animation")
    if field in parse_env_overrides(args.env):
        raise ValueError(f"--sweep {field}=... and --env {field}=... both set {field}: give it once")
    if field in FLAG_FIELDS and getattr(args, field) is not None:
        raise ValueError(f"--sweep {field}=... and --{field.replace('_', '-')} both set {field}: give it once")
    kwargs = env_kwargs(args)
    sizes = None
    if args.sizes is not None:
        sizes = parse_sizes(args.sizes)
        if args.n_bars is not None or field == "n_bars":
            raise ValueError("--sizes sets the number of bars: no --n-bars and no --sweep n_bars with it")
        kwargs = {k: v for k, v in kwargs.items() if k not in ("scenario", "n_bars")}  # as the size sweep
    planned = plan_field(field, values, [named_entry(p) for p in policies], sizes, kwargs)
    return field, values, policies, sizes, kwargs, planned


def run_from_args(args) -> int:
    """``barswarm-eval --sweep ...`` (``baselines.evaluate`` arguments): validate, run, print, write; exit status."""
    try:
        field, values, policies, sizes, kwargs, planned = _check(args)
        if args.out:  # last: nothing is removed unless everything else is fine
            results_dir(args.out, args.overwrite, RESULT_FILES)
    except (ValueError, TypeError, OSError) as exc:
        return fail(PROG, exc)
    seeds = list(range(args.seed, args.seed + args.episodes))
    meta = {"sizes": sizes, "policies": policies, "seeds": seeds, "overrides": kwargs}
    meta["env"] = {f"{value_key(v)}/{c.n_bars}": c.to_dict() for v, plan in planned for c, _ in plan}
    log = None
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_line = episode_logger(args.out / EPISODES_NAME)
        order = iter(value for value, p in planned for _, entries in p for _ in entries for _ in seeds)

        def log(episode):  # the JSON line carries the field's value, as the other files do
            write_line(Episode({field: next(order), **episode.row}))

    plan = [item for _, p in planned for item in p]
    try:
        rows = [e.row for e in evaluate(plan, seeds, not args.no_progress, log, keep_records=False)]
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
