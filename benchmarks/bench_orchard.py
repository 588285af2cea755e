"""Cost of the orchard's step against the plain aggregation step at the same N.

For each N and topology it records random actions, then times ``env.step`` alone on
replays of them: once on ``orchard_aggregate`` with ``orchard_rows`` x ``trees_per_row``
trunks (default 11 x 20 = 220), once on the plain ``random`` scenario with the same N,
topology and spawn density as ``benchmarks.bench_step``. The ratio is orchard / plain.

    python -m benchmarks.bench_orchard                  # N = 10 and 100, JSON at the end
    python -m benchmarks.bench_orchard --sizes 10 --steps 100 --out orchard.json

Never asserts (the target is a ratio <= 1.5; see docs/orchard.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from barswarm_env import barswarm_v0

from .bench_step import spawn_size
from .report import emit_json, machine

ROWS, TREES = 11, 20  # 220 trunks
TOPOLOGIES = ("complete", "proximity")


def time_steps(env, plan, repeats: int) -> float:
    """Best of ``repeats`` replays: seconds per ``env.step``."""
    best = np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for act in plan:
            env.step(act)
        best = min(best, (time.perf_counter() - t0) / len(plan))
    return best


def random_plan(env, steps: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    shape = env.action_space(env.possible_agents[0]).shape
    return [{a: rng.uniform(-1, 1, shape).astype(np.float32) for a in env.possible_agents} for _ in range(steps)]


def bench(n: int, topology: str, steps: int, repeats: int, rows: int, trees: int, embodiment: str) -> dict:
    common = {"n_bars": n, "topology": topology, "max_cycles": 10**9, "embodiment": embodiment}
    orchard = barswarm_v0.parallel_env(scenario="orchard_aggregate", orchard_rows=rows, trees_per_row=trees, **common)
    plain = barswarm_v0.parallel_env(scenario="random", spawn_size=spawn_size(n), **common)
    plan = random_plan(orchard, steps)
    for env in (orchard, plain):  # warm up (compiled kernels, caches)
        env.reset(seed=0)
        for act in plan[:5]:
            env.step(act)
    t_orchard = t_plain = np.inf
    for _ in range(repeats):  # alternated, so that a change of the machine's load hits both
        t_orchard = min(t_orchard, time_steps(orchard, plan, 1))
        t_plain = min(t_plain, time_steps(plain, plan, 1))
    return {
        "n": n,
        "topology": topology,
        "embodiment": embodiment,
        "trunks": len(orchard.unwrapped.scenario.statics),
        "steps": steps,
        "orchard_ms": 1e3 * t_orchard,
        "plain_ms": 1e3 * t_plain,
        "ratio": t_orchard / t_plain,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_orchard", description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="10,100", help="comma-separated N (default: %(default)s)")
    p.add_argument("--topologies", default=",".join(TOPOLOGIES), help="default: %(default)s")
    p.add_argument("--embodiment", default="bar", help="bar or unicycle (default: %(default)s)")
    p.add_argument("--steps", type=int, default=200, help="steps per replay (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=5, help="replays, best kept (default: %(default)s)")
    p.add_argument("--rows", type=int, default=ROWS, help="orchard_rows (default: %(default)s)")
    p.add_argument("--trees", type=int, default=TREES, help="trees_per_row (default: %(default)s)")
    p.add_argument("--out", default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        for topology in args.topologies.split(","):
            row = bench(n, topology, args.steps, args.repeats, args.rows, args.trees, args.embodiment)
            rows.append(row)
            print(
                f"N={n:4d} {topology:9s} trunks={row['trunks']} orchard {row['orchard_ms']:.3f} ms  "
                f"plain {row['plain_ms']:.3f} ms  ratio {row['ratio']:.2f}",
                flush=True,
            )
    emit_json({"machine": machine(), "rows": rows}, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
