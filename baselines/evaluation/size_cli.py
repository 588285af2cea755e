"""Size sweep: the baselines at several swarm sizes (``barswarm-eval --sizes 3,10,30,100``).

Each size N runs on ``barswarm_env.sizing.sized_kwargs(N)`` (the paper's density,
episode length and aggregation threshold scaled with N, every graph neighbour
observed, the clearance barrier) of the ``--scenario`` (or ``--env scenario=...``; an
orchard keeps its own spawn region), then the caller's ``--topology``, ``--consensus`` and
``--env KEY=VALUE`` overrides. The options are checked (``check_run_options``, as for one
setting) before ``--out`` is touched. Every policy runs on the same
seeds at every size. The rollout, the per-episode metrics (including
``clusters``, the connected components of the final proximity graph), the
statistic and the files are those of ``baselines.evaluation`` (``sizes``):
``sweep.json``, ``sweep.csv``, ``sweep.md`` and ``sweep_<metric>.png``.

``python -m baselines.size_sweep --merge DIR ... --out DIR`` joins the records of
several sweeps (e.g. seeds run in chunks) into one set of outputs.
"""

from __future__ import annotations

import sys
from pathlib import Path

from baselines.policies import DEFAULT_POLICIES

from .command_line import fail, results_dir
from .eval_args import EPISODES_NAME, RESULT_FILES, env_kwargs, parse_policies
from .metrics import components, final_clusters  # noqa: F401  (their home before the core)
from .options import check_run_options
from .rollout import EpisodeError, evaluate, named_entry
from .sizes import merge, plan_sizes, write_sweep
from .writers import episode_logger, read_json, size_table

PROG = "barswarm-eval"
#: Policies of the sweep when ``--policies`` is left at the evaluation's default.
SWEEP_POLICIES = ("expert", "expert_bare", "point_mass")


def sweep(sizes, policies, seeds, overrides: dict, progress: bool = True) -> list[dict]:
    """One metric record per (size, policy, seed) of the named ``policies``."""
    plan, _ = plan_sizes(sizes, [named_entry(p) for p in policies], {}, overrides)
    return [e.row for e in evaluate(plan, seeds, progress, keep_records=False)]


def write_outputs(rows, out: Path, meta: dict, skipped=()) -> list[Path]:
    """``baselines.evaluation.sizes.write_sweep``."""
    return write_sweep(rows, out, meta, skipped)


def run_from_args(args) -> int:
    """``barswarm-eval --sizes ...`` (``baselines.evaluate`` arguments): validate, sweep, print, write; exit status."""
    try:
        overrides = env_kwargs(args)  # --scenario (and --env scenario=...) is kept: the sweep scales that scenario
        sizes = check_run_options(args)
        if args.n_bars is not None or "n_bars" in overrides:
            raise ValueError("--n-bars and --sizes are exclusive (so is --env n_bars=...): --sizes sets the bar count")
        default = args.policies == ",".join(DEFAULT_POLICIES)
        policies = parse_policies(",".join(SWEEP_POLICIES) if default else args.policies, args.shield)
        # builds every env and policy once, so a bad override fails here, in one line
        plan, _ = plan_sizes(sizes, [named_entry(p) for p in policies], {}, overrides)
        if args.out:  # last: nothing is removed unless everything else is fine
            results_dir(args.out, args.overwrite, RESULT_FILES)
    except (ValueError, TypeError, OSError) as exc:
        return fail(PROG, exc)
    seeds = list(range(args.seed, args.seed + args.episodes))
    meta = {"sizes": sizes, "policies": policies, "seeds": seeds, "overrides": overrides}
    meta["env"] = {config.n_bars: config.to_dict() for config, _ in plan}
    log = None
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        log = episode_logger(args.out / EPISODES_NAME)
    try:
        rows = [e.row for e in evaluate(plan, seeds, not args.no_progress, log, keep_records=False)]
    except EpisodeError as exc:
        if args.out:
            done = [e.row for e in exc.episodes]
            write_outputs(done, args.out, {**meta, "complete": False, "error": str(exc)})
        return fail(PROG, f"{exc}; {len(exc.episodes)} episodes finished" + (f", in {args.out}" if args.out else ""))
    print(f"sizes {sizes}, policies {policies}, seeds {seeds[0]}..{seeds[-1]}, overrides {overrides}")
    print(size_table(rows, policies=policies))
    if args.out:
        written = write_outputs(rows, args.out, {**meta, "complete": True})
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m baselines.size_sweep", description="merge size sweeps")
    p.add_argument("--merge", nargs="+", type=Path, required=True, help="sweep output directories")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    missing = [str(d) for d in args.merge if not (d / "sweep.json").is_file()]
    if missing:
        print(f"size_sweep: error: no sweep.json in {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        written = merge(args.merge, args.out)
    except ValueError as exc:
        print(f"size_sweep: error: {exc}", file=sys.stderr)
        return 2
    data = read_json(written[0])
    print(size_table(data["episodes"], data["skipped"], data.get("policies")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
