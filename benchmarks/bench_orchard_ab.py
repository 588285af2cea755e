"""The orchard's step against the plain step, interleaved in fresh processes: issue 25's orchard ratio, load-robust.

``bench_step``'s orchard rows alternate the orchard's replays with a plain row's in one process, and a single
run's N = 10 ratio still moves by 0.2 with the machine's load. This starts, for each case (topology, N) and
each checkout, two ``bench_step_ab`` workers (``--scenario orchard``: ``orchard_aggregate`` with 220 trunks;
the plain spawn square of ``bench_step``), alternates short bursts of random-action steps between all of them
(order reversed every round), times each burst in process CPU time and reports per checkout the fastest burst
of each and the median over rounds of the orchard's burst over the plain one of the same round. With two or
more checkouts it also gives each checkout's orchard over the first's (the same round's bursts).

    python -m benchmarks.bench_orchard_ab --checkouts .                       # this checkout, 4 cases
    python -m benchmarks.bench_orchard_ab --checkouts /path/to/main,. --cases complete/10,proximity/10 --rounds 60

Prints one JSON line per case, then the whole JSON. Never asserts (the target is a ratio <= 1.3).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys

from . import bench_step_ab

CASES = [(t, n) for t in ("complete", "proximity") for n in (10, 100)]
SCENARIOS = ("plain", "orchard")


def parse_cases(text: str | None) -> list[tuple[str, int]]:
    """``--cases`` (comma-separated topology/N, each one of ``CASES``), or every case; ValueError."""
    if text is None:
        return list(CASES)
    known = {f"{t}/{n}": (t, n) for t, n in CASES}
    chosen = [c.strip() for c in text.split(",") if c.strip()]
    unknown = [c for c in chosen if c not in known]
    if unknown or not chosen:
        raise ValueError(f"--cases {text!r} is invalid: {unknown or 'empty'}; choose from {', '.join(known)}")
    return [known[c] for c in chosen]


def parse_checkouts(text: str) -> list[str]:
    """``--checkouts`` (comma-separated directories, each holding barswarm_env); ValueError."""
    dirs = [d.strip() for d in text.split(",") if d.strip()]
    missing = [d for d in dirs if not (pathlib.Path(d) / "barswarm_env").is_dir()]
    if missing or not dirs:
        raise ValueError(f"--checkouts {text!r} is invalid: {missing or 'empty'}; need folders holding barswarm_env")
    return [str(pathlib.Path(d).resolve()) for d in dirs]


def compare(dirs: list[str], rounds: int, cases=CASES, api: str = "array") -> list[dict]:
    """The interleaved bursts of every case: a plain and an orchard worker per checkout."""
    rows = []
    for topology, n in cases:
        workers = [(k, s) for k in range(len(dirs)) for s in SCENARIOS]
        procs = {}
        for k, scenario in workers:
            cmd = [sys.executable, bench_step_ab.__file__, "--worker", "bar", topology, str(n), scenario, api]
            env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": dirs[k], "BARSWARM_BACKEND": "auto"}
            procs[k, scenario] = subprocess.Popen(
                cmd, cwd=dirs[k], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
            )
        for p in procs.values():
            if p.stdout.readline().strip() != "ready":
                raise RuntimeError(f"a worker of case {topology}/{n} did not start")
        times = bench_step_ab.interleaved_bursts(procs, rounds, bench_step_ab.burst_steps(n))
        row = {"topology": topology, "n_bars": n, "api": api, "checkouts": []}
        for k, d in enumerate(dirs):
            orchard, plain = times[k, "orchard"], times[k, "plain"]
            entry = {
                "checkout": d,
                "orchard_us": round(min(orchard), 1),
                "plain_us": round(min(plain), 1),
                "median_orchard_over_plain": round(statistics.median(o / p for o, p in zip(orchard, plain)), 3),
            }
            if k:
                first = times[0, "orchard"]
                entry["median_orchard_over_first"] = round(statistics.median(o / f for o, f in zip(orchard, first)), 3)
            row["checkouts"].append(entry)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_orchard_ab", description=__doc__.splitlines()[0])
    p.add_argument("--checkouts", default=".", help="comma-separated checkouts (default: %(default)s)")
    p.add_argument("--cases", default=None, help="comma-separated topology/N (default: all 4)")
    p.add_argument("--rounds", type=int, default=30, help="bursts per worker and case (default: %(default)s)")
    p.add_argument("--api", default="array", help="array (step_array) or dict (env.step on dicts; default array)")
    args = p.parse_args(argv)
    try:
        dirs = parse_checkouts(args.checkouts)
        cases = parse_cases(args.cases)
        if args.rounds < 1:
            raise ValueError(f"--rounds {args.rounds} is invalid: need at least 1")
        if args.api not in bench_step_ab.APIS:
            raise ValueError(f"--api {args.api!r} is invalid: choose from {', '.join(bench_step_ab.APIS)}")
    except ValueError as exc:
        print(f"bench_orchard_ab: error: {exc}", file=sys.stderr)
        return 2
    rows = compare(dirs, args.rounds, cases, args.api)
    print(json.dumps({"checkouts": dirs, "api": args.api, "rounds": args.rounds, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
