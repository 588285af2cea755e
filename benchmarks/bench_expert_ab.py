"""The expert's cost over the env step's, for two checkouts side by side, interleaved (same machine load).

``bench_expert`` measures one checkout at a time; to compare an expert with the one before it on a
shared machine, this starts one worker process per checkout for each case (N, backend; the complete
graph with every neighbour observed, ``sizing.sized_kwargs(N)``; ``--scenario orchard_transit`` or
``orchard_aggregate``: that preset with N bars and the orchard expert). Each worker records the expert's
observations and actions on a seeded rollout, then on every request times one burst of the expert
on those observations and one burst of ``env.step`` replaying those actions from the same reset
(process CPU time; the reset is not timed). Bursts alternate between the checkouts, the order
reversed every round. It reports per checkout the fastest policy and step bursts and their ratio,
the median over rounds of each round's policy / step, and the median over rounds of the
per-round ratio of policy times b / a.

    python -m benchmarks.bench_expert_ab --a /path/to/base --b /path/to/branch [--sizes 10,100]

Backend ``numpy`` is an install without numba: the workers cannot import it (a meta-path hook
refuses it), so both checkouts' env and expert run their numpy paths whatever each reads from
``BARSWARM_BACKEND``. Prints one JSON line per case, then the whole JSON. Never asserts.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

STEPS = {10: 100, 100: 10}


class HideNumba:
    """Meta-path finder refusing ``numba``: the worker runs as an install without it."""

    def find_spec(self, name, path=None, target=None):
        if name == "numba" or name.startswith("numba."):
            raise ImportError(f"{name} is hidden by bench_expert_ab (backend numpy)")
        return None


def worker(n: int, steps: int, backend: str, scenario: str) -> None:
    """Record the expert's rollout, then for every line on stdin print 'policy_us step_us' of one burst."""
    import warnings

    if backend == "numpy":
        sys.meta_path.insert(0, HideNumba())

    import numpy as np

    from barswarm_env import barswarm_v0, kernels
    from barswarm_env.sizing import sized_kwargs
    from baselines.policies import make_policy

    assert kernels.AVAILABLE == (backend == "numba")
    warnings.simplefilter("ignore")
    base = sized_kwargs(n) if scenario == "sized" else {"scenario": scenario, "n_bars": n}
    env = barswarm_v0.parallel_env(**{**base, "max_cycles": 10**9})
    policy = make_policy("expert", env, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(5):  # warm-up (compilation, caches)
        obs, *_ = env.step(policy(obs))
    obs, _ = env.reset(seed=0)
    seen, plan = [], []
    for _ in range(steps):
        act = policy(obs)
        seen.append(obs)
        plan.append(act)
        obs, *_ = env.step(act)
    np.asarray(0)  # numpy imported before the timing starts
    print("ready", flush=True)
    for _ in sys.stdin:
        t0 = time.process_time()
        for o in seen:
            policy(o)
        policy_us = (time.process_time() - t0) / steps * 1e6
        env.reset(seed=0)
        t0 = time.process_time()
        for act in plan:
            env.step(act)
        step_us = (time.process_time() - t0) / steps * 1e6
        print(policy_us, step_us, flush=True)


def compare(dirs: dict[str, str], sizes, backends, rounds: int, scenario: str = "sized") -> list[dict]:
    rows, names = [], list(dirs)
    for backend in backends:
        for n in sizes:
            cmd = [sys.executable, __file__, "--worker", str(n), str(STEPS.get(n, 20)), backend, scenario]
            procs = {
                k: subprocess.Popen(
                    cmd, cwd=d, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": d}, stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE, text=True,
                )
                for k, d in dirs.items()
            }  # fmt: skip
            for p in procs.values():
                assert p.stdout.readline().strip() == "ready"
            times = {k: [] for k in names}
            for r in range(rounds):
                for k in names if r % 2 == 0 else names[::-1]:
                    procs[k].stdin.write("go\n")
                    procs[k].stdin.flush()
                    times[k].append(tuple(float(x) for x in procs[k].stdout.readline().split()))
            for p in procs.values():
                p.stdin.close()
                p.wait()
            row = {"scenario": scenario, "backend": backend, "n_bars": n}
            for k in names:
                policy_us, step_us = min(t[0] for t in times[k]), min(t[1] for t in times[k])
                row.update({f"{k}_policy_us": round(policy_us, 1), f"{k}_step_us": round(step_us, 1)})
                row[f"{k}_policy_over_step"] = round(policy_us / step_us, 3)
                # the same ratio per round (policy and step bursts back to back), its median: less load noise
                row[f"{k}_median_policy_over_step"] = round(statistics.median(t[0] / t[1] for t in times[k]), 3)
            for k in names[1:]:
                ratios = [b[0] / a[0] for b, a in zip(times[k], times[names[0]])]
                row[f"median_policy_ratio_{k}_over_{names[0]}"] = round(statistics.median(ratios), 3)
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--a", help="checkout A (the reference), a directory holding barswarm_env and baselines")
    p.add_argument("--b", help="checkout B")
    p.add_argument("--sizes", default="10,100", help="comma-separated N (default 10,100)")
    p.add_argument("--backends", default="numba,numpy", help="comma-separated, from numba,numpy")
    p.add_argument("--rounds", type=int, default=7, help="bursts per checkout and case")
    p.add_argument(
        "--scenario", default="sized", help="sized (default), or orchard_aggregate / orchard_transit with N bars"
    )
    p.add_argument("--worker", nargs=4, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(int(args.worker[0]), int(args.worker[1]), args.worker[2], args.worker[3])
        return 0
    if not (args.a and args.b):
        p.error("--a and --b are required")
    sizes = [int(s) for s in args.sizes.split(",")]
    backends = args.backends.split(",")
    if any(b not in ("numba", "numpy") for b in backends) or any(n < 2 for n in sizes):
        p.error(f"--sizes {args.sizes!r} / --backends {args.backends!r}: need N >= 2 and backends numba, numpy")
    if args.scenario not in ("sized", "orchard_aggregate", "orchard_transit"):
        p.error(f"--scenario {args.scenario!r} is invalid: choose from sized, orchard_aggregate, orchard_transit")
    dirs = {"a": args.a, "b": args.b}
    print(json.dumps({"checkouts": dirs, "rows": compare(dirs, sizes, backends, args.rounds, args.scenario)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
