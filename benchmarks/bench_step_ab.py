"""env.step of two checkouts side by side, interleaved, so that both see the same machine load.

``bench_step`` times one checkout at a time; on a shared machine the load changes between
two such runs by more than the differences looked for (runs of the same code differed by
30 % and more). This starts one worker process per checkout for each case (embodiment,
topology, N; random actions in [-1, 1] through ``step_array``, or with ``--api dict`` through
``env.step`` on per-agent dicts built beforehand), then alternates short bursts
of steps between them (order reversed every round) and times each burst in process CPU
time. It reports the fastest burst of each and the median of the per-round ratios b / a.

    python -m benchmarks.bench_step_ab --a /path/to/main --b /path/to/branch [--c /path/to/base]
    python -m benchmarks.bench_step_ab --a A --b B --cases bar/complete/10 --rounds 200   # one case, long
    python -m benchmarks.bench_step_ab --a A --b B --scenario orchard --cases bar/complete/10,bar/proximity/10
    python -m benchmarks.bench_step_ab --a A --b B --api dict --cases bar/complete/10,bar/proximity/10

Prints one JSON line per case, then the whole JSON. Never asserts.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import time

CASES = [(e, t, n) for e in ("bar", "unicycle") for t in ("complete", "proximity") for n in (10, 100)]


#: ``--scenario orchard``: bench_step's orchard (``orchard_aggregate``, 11 rows x 20 trees, 220 trunks).
ORCHARD = {"scenario": "orchard_aggregate", "orchard_rows": 11, "trees_per_row": 20}
SCENARIOS = ("plain", "orchard")
#: ``--api``: ``step_array`` on (N, action size) arrays, or ``env.step`` on dicts of the same rows.
APIS = ("array", "dict")


def worker(embodiment: str, topology: str, n: int, scenario: str = "plain", api: str = "array") -> None:
    """Build the env, then for every line "steps" on stdin print the CPU microseconds per step."""
    import warnings

    import numpy as np

    from barswarm_env import barswarm_v0

    warnings.simplefilter("ignore")
    where = ORCHARD if scenario == "orchard" else {"spawn_size": 6.0 * (n / 10) ** 0.5}
    env = barswarm_v0.parallel_env(
        n_bars=n, topology=topology, embodiment=embodiment, max_cycles=10**9, **where
    ).unwrapped
    assert pathlib.Path(barswarm_v0.__file__).resolve().is_relative_to(pathlib.Path.cwd().resolve())
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (2000, n, env.action_space("bar_0").shape[0]))
    step = env.step_array
    if api == "dict":  # the same rows, one dict per step (built here, not timed)
        acts = [dict(zip(env.possible_agents, a)) for a in acts]
        step = env.step
    k = 0
    for a in acts[:20]:  # warm-up (compilation, caches)
        step(a)
    print("ready", flush=True)
    for line in sys.stdin:
        steps = int(line)
        t0 = time.process_time()
        for _ in range(steps):
            step(acts[k % len(acts)])
            k += 1
        print((time.process_time() - t0) / steps * 1e6, flush=True)


def parse_cases(text: str | None) -> list[tuple[str, str, int]]:
    """``--cases`` (comma-separated embodiment/topology/N, each one of ``CASES``), or every case; ValueError."""
    if text is None:
        return list(CASES)
    known = {f"{e}/{t}/{n}": (e, t, n) for e, t, n in CASES}
    chosen = [c.strip() for c in text.split(",") if c.strip()]
    unknown = [c for c in chosen if c not in known]
    if unknown or not chosen:
        raise ValueError(f"--cases {text!r} is invalid: {unknown or 'empty'}; choose from {', '.join(known)}")
    return [known[c] for c in chosen]


def compare(
    dirs: dict[str, str], rounds: int, cases=CASES, backend="auto", scenario: str = "plain", api: str = "array"
) -> list:
    """The interleaved bursts of every case; ``backend`` is every worker's ``BARSWARM_BACKEND``, or a dict of
    one per checkout name (``bench_step`` compares one checkout's numpy and compiled paths that way)."""
    rows = []
    names = list(dirs)
    backends = backend if isinstance(backend, dict) else dict.fromkeys(names, backend)
    for embodiment, topology, n in cases:
        # this file runs the worker in every checkout (which need not have it): PYTHONPATH picks its barswarm_env
        cmd = [sys.executable, __file__, "--worker", embodiment, topology, str(n), scenario, api]
        env = {"PATH": "/usr/bin:/bin"}
        procs = {
            k: subprocess.Popen(
                cmd, cwd=d, env={**env, "PYTHONPATH": d, "BARSWARM_BACKEND": backends[k]},
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            )
            for k, d in dirs.items()
        }  # fmt: skip
        for p in procs.values():
            assert p.stdout.readline().strip() == "ready"
        times = interleaved_bursts(procs, rounds, burst_steps(n))
        row = {"embodiment": embodiment, "topology": topology, "n_bars": n, "scenario": scenario, "api": api}
        row.update({f"{k}_us": round(min(times[k]), 1) for k in names})
        for k in names[1:]:
            ratios = [b / a for b, a in zip(times[k], times[names[0]])]
            row[f"median_ratio_{k}_over_{names[0]}"] = round(statistics.median(ratios), 3)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def burst_steps(n: int) -> int:
    """Steps of one timed burst of a worker at ``n`` bars."""
    return 100 if n <= 10 else 15


def interleaved_bursts(procs: dict, rounds: int, steps: int) -> dict:
    """Per worker (the keys of ``procs``, started workers), the seconds of each of ``rounds`` bursts of ``steps``
    steps, the workers taken in turn and in reverse order every other round (none always goes first); then
    closes the workers."""
    keys = list(procs)
    times = {k: [] for k in keys}
    for r in range(rounds):
        for k in keys if r % 2 == 0 else keys[::-1]:
            procs[k].stdin.write(f"{steps}\n")
            procs[k].stdin.flush()
            times[k].append(float(procs[k].stdout.readline()))
    for p in procs.values():
        p.stdin.close()
        p.wait()
    return times


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--a", help="checkout A (the reference), a directory holding barswarm_env")
    p.add_argument("--b", help="checkout B")
    p.add_argument("--c", default=None, help="optional checkout C")
    p.add_argument("--rounds", type=int, default=15, help="bursts per checkout and case")
    p.add_argument("--cases", default=None, help="comma-separated embodiment/topology/N (default: all 8)")
    p.add_argument("--backend", default="auto", help="BARSWARM_BACKEND of the workers: auto, numpy or numba")
    p.add_argument("--scenario", default="plain", help="plain (spawn square) or orchard (220 trunks; default plain)")
    p.add_argument("--api", default="array", help="array (step_array) or dict (env.step on dicts; default array)")
    p.add_argument("--worker", nargs=5, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(args.worker[0], args.worker[1], int(args.worker[2]), args.worker[3], args.worker[4])
        return 0
    if not (args.a and args.b):
        p.error("--a and --b are required")
    try:
        cases = parse_cases(args.cases)
        if args.backend not in ("auto", "numpy", "numba"):
            raise ValueError(f"--backend {args.backend!r} is invalid: choose from auto, numpy, numba")
        if args.rounds < 1:
            raise ValueError(f"--rounds {args.rounds} is invalid: need at least 1")
        if args.scenario not in SCENARIOS:
            raise ValueError(f"--scenario {args.scenario!r} is invalid: choose from {', '.join(SCENARIOS)}")
        if args.api not in APIS:
            raise ValueError(f"--api {args.api!r} is invalid: choose from {', '.join(APIS)}")
        if args.scenario == "orchard" and any(e != "bar" for e, _, _ in cases):
            raise ValueError(f"--scenario orchard is invalid with --cases {args.cases!r}: the orchard rows are bars'")
    except ValueError as exc:
        print(f"bench_step_ab: error: {exc}", file=sys.stderr)
        return 2
    dirs = {"a": args.a, "b": args.b, **({"c": args.c} if args.c else {})}
    rows = compare(dirs, args.rounds, cases, args.backend, args.scenario, args.api)
    out = {"checkouts": dirs, "backend": args.backend, "scenario": args.scenario, "api": args.api, "rows": rows}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
