"""Size sweeps: the same policies and seeds at several swarm sizes (``--sizes 3,10,30,100``).

Each size N runs on ``barswarm_env.sizing.sized_kwargs(N)`` (the paper's density,
episode length and aggregation threshold scaled with N, every graph neighbour
observed, the clearance barrier) on top of a base env and under the caller's
overrides (``size_config``). ``plan_sizes`` builds every policy once at every size:
a policy that cannot act there (a trained model whose observation layout does not
fit N, ``training.core.layout.LayoutMismatchError``) is left out at that size with the
reason, and the outputs carry a row that says so.

``write_sweep`` writes ``sweep.json`` (metadata, every episode's record, the
aggregate of every (N, policy) and the skipped pairs), ``sweep.csv`` (one row per
size, policy and seed), ``sweep.md`` (``writers.size_table``: a ``not run`` row and
its reason for each skipped pair) and ``sweep_<metric>.png`` (``plots.plot_against_n``). ``merge`` joins the records of
several sweeps with the same overrides (e.g. seeds run in chunks), also from the command line::

    python -m baselines.evaluation.sizes --merge DIR ... --out DIR

``sweep`` is the records of named policies at several sizes, without files (``barswarm-eval
--sizes``, ``cli.run_sizes``, is the command).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from barswarm_env import make_config
from barswarm_env.capacity import check_fits
from barswarm_env.sizing import SIZED_SCENARIO, sized_kwargs

from .aggregate import aggregate
from .metrics import complete, metric_keys
from .plots import plot_against_n
from .rollout import evaluate, named_entry
from .writers import read_json, size_table, write_csv, write_json

#: What a sweep writes (patterns, for ``--overwrite``).
SWEEP_FILES = (r"sweep\.(json|csv|md)", r"sweep_.+\.png")


def parse_sizes(text: str) -> list[int]:
    """``"3,10,30"`` -> [3, 10, 30]; a clear ValueError for anything else (an empty entry, a repeated size)."""
    example = "e.g. --sizes 3,10,30,100"
    parts = [s.strip() for s in str(text).split(",")]
    try:
        sizes = [int(s) for s in parts]
    except ValueError:
        sizes = []
    if not sizes or any(n < 2 for n in sizes):
        raise ValueError(f"--sizes {text!r} is invalid: expected comma-separated ints >= 2, {example}")
    repeated = sorted({n for n in sizes if sizes.count(n) > 1})
    if repeated:
        raise ValueError(
            f"--sizes {text!r} is invalid: size {repeated[0]} is given more than once (each size's episodes are its "
            f"seeds; raise --episodes for more), {example}"
        )
    return sizes


def size_config(n: int, base: dict, overrides: dict):
    """Config of size ``n``: ``base`` (e.g. a model's env), then the sizing rule, then ``overrides``.

    The sizing rule is that of the scenario the result runs (``overrides``' or ``base``'s;
    ``paper_simulation`` by default): an orchard keeps its own spawn region (``sized_kwargs``).
    """
    scenario = overrides.get("scenario", base.get("scenario", SIZED_SCENARIO))
    config = make_config(**{**base, **sized_kwargs(n, scenario=scenario), **overrides})
    check_fits(config)  # the envs of this size must fit this machine: refused before anything is written
    return config


def plan_sizes(sizes, entries, base: dict, overrides: dict, does_not_fit=()):
    """``(plan, skipped)``: per size its config and the entries that build there.

    An entry whose ``build`` raises one of ``does_not_fit`` at a size is skipped there
    (``{"n_bars", "policy", "reason"}``); any other error propagates.
    """
    from barswarm_env import barswarm_v0

    plan, skipped = [], []
    for n in sizes:
        config = size_config(n, base, overrides)
        probe = barswarm_v0.parallel_env(config=config)
        fitting = []
        for e in entries:
            try:
                e.build(probe, 0)
            except tuple(does_not_fit) as exc:
                skipped.append({"n_bars": n, "policy": e.name, "reason": str(exc)})
                continue
            fitting.append(e)
        probe.close()
        plan.append((config, fitting))
    return plan, skipped


def write_sweep(rows, out: Path, meta: dict, skipped=()) -> list[Path]:
    """sweep.json, sweep.csv, sweep.md and a plot per metric against N (see the module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    stats = aggregate(rows, ("n_bars", "policy"))
    data = {
        **meta,
        "episodes": rows,
        "aggregate": {f"{n}/{p}": v for (n, p), v in stats.items()},
        "skipped": list(skipped),
    }
    written = [write_json(out / "sweep.json", data), write_csv(out / "sweep.csv", rows)]
    (out / "sweep.md").write_text(size_table(rows, skipped, meta.get("policies")) + "\n")
    written.append(out / "sweep.md")
    written += [plot_against_n(stats, k, out / f"sweep_{k}.png") for k in metric_keys(complete(rows))]
    return written


def merge(dirs, out: Path) -> list[Path]:
    """Join the ``sweep.json`` records of several sweep directories and write one set of outputs to ``out``."""
    rows, skipped, meta = [], [], {"merged": [str(d) for d in dirs]}
    for d in dirs:
        data = read_json(Path(d) / "sweep.json")
        if data.get("overrides") != meta.setdefault("overrides", data.get("overrides")):
            raise ValueError(f"{d} has overrides {data.get('overrides')}, not {meta['overrides']}: merge only like")
        rows += data["episodes"]
        skipped += data.get("skipped", [])
        meta.setdefault("env", {}).update(data.get("env", {}))
    rows.sort(key=lambda r: (r["n_bars"], r["policy"], r["seed"]))
    return write_sweep(rows, out, meta, skipped)


def sweep(sizes, policies, seeds, overrides: dict, progress: bool = True) -> list[dict]:
    """One metric record per (size, policy, seed) of the named ``policies`` (``baselines.policies`` names)."""
    plan, _ = plan_sizes(sizes, [named_entry(p) for p in policies], {}, overrides)
    return [e.row for e in evaluate(plan, seeds, progress, keep_records=False)]


def main(argv=None) -> int:
    """``python -m baselines.evaluation.sizes --merge DIR ... --out DIR``: one set of outputs from several sweeps."""
    p = argparse.ArgumentParser(prog="python -m baselines.evaluation.sizes", description="merge size sweeps")
    p.add_argument("--merge", nargs="+", type=Path, required=True, help="sweep output directories")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    missing = [str(d) for d in args.merge if not (d / "sweep.json").is_file()]
    if missing:
        print(f"sizes: error: no sweep.json in {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        written = merge(args.merge, args.out)
    except ValueError as exc:
        print(f"sizes: error: {exc}", file=sys.stderr)
        return 2
    data = read_json(written[0])
    print(size_table(data["episodes"], data["skipped"], data.get("policies")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
