"""Python calls per ``step_array`` (or ``env.step``), by function: the step's Python work, which load cannot move.

On a live episode (random actions in [-1, 1], spawn square 6 m * sqrt(N / 10), or with ``--scenario
orchard`` bench_step's orchard of 220 trunks), ``--reps`` steps
run under ``cProfile``; each function's call count is divided by the steps. Imports nothing but
``barswarm_env``, so it runs on another checkout too (its ``barswarm_env`` first on the path):

    python -m benchmarks.step_calls --topology complete --n 10
    python -m benchmarks.step_calls --topology proximity --n 10 --scenario orchard   # bench_step's orchard
    python -m benchmarks.step_calls --topology complete --n 10 --api dict   # env.step on per-agent dicts
    (cd OTHER_CHECKOUT && PYTHONPATH=. python /path/to/benchmarks/step_calls.py)

Prints the JSON (``calls_per_step`` and ``by_function``). Never asserts; counts, not times.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import warnings

import numpy as np

#: ``--scenario orchard``: bench_step's orchard (``orchard_aggregate``, 11 rows x 20 trees, 220 trunks).
ORCHARD = {"scenario": "orchard_aggregate", "orchard_rows": 11, "trees_per_row": 20}


def calls_per_step(topology: str, n: int, reps: int, scenario: str = "plain", api: str = "array") -> dict:
    from barswarm_env import barswarm_v0

    warnings.simplefilter("ignore")
    where = ORCHARD if scenario == "orchard" else {"spawn_size": 6.0 * (n / 10) ** 0.5}
    env = barswarm_v0.parallel_env(n_bars=n, topology=topology, max_cycles=10**9, **where)
    base = env.unwrapped
    base.reset(seed=0)
    size = base.action_space(base.agents[0]).shape[0]
    acts = np.random.default_rng(0).uniform(-1, 1, (reps, n, size))
    step = base.step_array
    if api == "dict":  # the same rows as per-agent dicts, built before the profile
        acts, step = [dict(zip(base.possible_agents, a)) for a in acts], base.step
    for a in acts[:50]:  # warm-up (compilation, caches)
        step(a)
    profile = cProfile.Profile()
    profile.enable()
    for a in acts:
        step(a)
    profile.disable()
    counts: dict[str, float] = {}
    for (path, _, name), (_, calls, *_) in pstats.Stats(profile).stats.items():
        key = f"{path.split('/')[-1]}:{name}"
        counts[key] = counts.get(key, 0.0) + calls / reps
    return {
        "scenario": scenario,
        "api": api,
        "topology": topology,
        "n_bars": n,
        "calls_per_step": round(sum(counts.values()), 2),
        "by_function": {k: round(v, 2) for k, v in sorted(counts.items())},
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--topology", default="complete", help="complete or proximity (default complete)")
    p.add_argument("--n", type=int, default=10, help="bars (default 10)")
    p.add_argument("--reps", type=int, default=2000, help="profiled steps (default 2000)")
    p.add_argument("--scenario", default="plain", help="plain (spawn square) or orchard (220 trunks; default plain)")
    p.add_argument("--api", default="array", help="array (step_array) or dict (env.step on dicts; default array)")
    args = p.parse_args(argv)
    if args.n < 2 or args.reps < 1 or args.topology not in ("complete", "proximity"):
        print(f"step_calls: error: --n {args.n} / --reps {args.reps} / --topology {args.topology!r} are invalid: "
              "need n >= 2, reps >= 1, topology complete or proximity", file=sys.stderr)  # fmt: skip
        return 2
    if args.scenario not in ("plain", "orchard"):
        print(f"step_calls: error: --scenario {args.scenario!r} is invalid: need plain or orchard", file=sys.stderr)
        return 2
    if args.api not in ("array", "dict"):
        print(f"step_calls: error: --api {args.api!r} is invalid: need array or dict", file=sys.stderr)
        return 2
    print(json.dumps(calls_per_step(args.topology, args.n, args.reps, args.scenario, args.api)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
