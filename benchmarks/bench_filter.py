"""Cost of the safety filter (``baselines.safety``) against the env's step, at every neighbour observed.

For each N and policy it builds ``barswarm_env.sizing.sized_kwargs(N)``, rolls the policy
out with the filter, timing the filter call alone (``SafetyFilter`` on the stacked
observations and the policy's actions; the policy itself is not timed) and recording the
filtered actions; then replays those actions from the same reset, timing ``env.step``
alone. The ratio filter / step is the number to watch: issue target at most 1 at N = 10
and 100. ``charge`` (every bar at full speed into its nearest neighbour) is the worst
case: nearly every bar's QP is solved every step. Times are CPU time of this process
(``time.process_time``). The filter runs its compiled path (``baselines.safety.kernel``) when
the env's backend is numba; ``BARSWARM_BACKEND=numpy`` measures the numpy reference (the JSON's
``backend`` says which ran).

    python -m benchmarks.bench_filter                 # N = 10, 100; expert, random, charge
    python -m benchmarks.bench_filter --quick --out filter.json
    python -m benchmarks.bench_filter --embodiment unicycle
    BARSWARM_BACKEND=numpy python -m benchmarks.bench_filter

Prints one line per row, then the JSON (also written to --out). Never asserts.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from barswarm_env import barswarm_v0
from barswarm_env.sizing import sized_kwargs
from barswarm_env.snapshot import backend_name
from baselines.policies import make_policy
from baselines.safety import SafetyFilter
from baselines.safety.bodies import BODIES

from .action_plan import replay_seconds
from .report import emit_json, machine

FULL_SIZES = (10, 100)
QUICK_SIZES = (3, 10)
POLICIES = ("expert", "random", "charge")


def bench(n: int, policy_name: str, steps: int, warmup: int = 3, embodiment: str = "bar") -> dict:
    env = barswarm_v0.parallel_env(**{**sized_kwargs(n), "max_cycles": 10**9, "embodiment": embodiment})
    policy = make_policy(policy_name, env, seed=0)
    flt = SafetyFilter(env)

    def run(count, clock):
        obs, _ = env.reset(seed=0)
        plan, spent, changed = [], 0.0, 0
        for _ in range(count):
            proposed = policy(obs)
            agents = list(obs)
            stacked = np.stack([obs[a] for a in agents])
            acts = np.stack([proposed[a] for a in agents])
            t0 = clock()
            filtered, step = flt(stacked, acts)
            spent += clock() - t0
            changed += int(step.intervened.sum())
            act = {a: filtered[k] for k, a in enumerate(agents)}
            plan.append(act)
            obs, *_ = env.step(act)
        return plan, spent, changed

    run(warmup, time.process_time)  # compile kernels, warm caches
    plan, filter_time, changed = run(steps, time.process_time)
    env.reset(seed=0)
    env_time = replay_seconds(env, plan, time.process_time)
    env.close()
    return {
        "n_bars": n,
        "embodiment": embodiment,
        "policy": policy_name,
        "steps": steps,
        "intervention_rate": changed / (steps * n),
        "filter_us": 1e6 * filter_time / steps,
        "step_us": 1e6 * env_time / steps,
        "filter_over_step": filter_time / env_time,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench_filter", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=f"sizes {QUICK_SIZES}, few steps (a smoke test)")
    p.add_argument("--sizes", default=None, help=f"comma-separated N (default: {','.join(map(str, FULL_SIZES))})")
    p.add_argument("--steps", type=int, default=None, help="timed steps per row (default 100, quick 5)")
    p.add_argument("--embodiment", default="bar", choices=sorted(BODIES), help="the bars' embodiment (default bar)")
    p.add_argument("--out", default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    try:
        text = args.sizes or ",".join(map(str, QUICK_SIZES if args.quick else FULL_SIZES))
        steps = args.steps if args.steps is not None else (5 if args.quick else 100)
        sizes = [int(s) for s in text.split(",")] if all(s.strip().isdigit() for s in text.split(",")) else [0]
        if steps < 1 or any(n < 2 for n in sizes):
            raise ValueError(f"--sizes {text!r} / --steps {steps} are invalid: need N >= 2 and steps >= 1")
    except ValueError as exc:
        print(f"bench_filter: error: {exc}", file=sys.stderr)
        return 2
    rows = []
    for n in sizes:
        for name in POLICIES:
            row = bench(n, name, steps, embodiment=args.embodiment)
            rows.append(row)
            print(
                f"N={n:4d} {name:7s} interventions {row['intervention_rate']:5.3f}  filter "
                f"{row['filter_us'] / 1e3:7.2f} ms  step {row['step_us'] / 1e3:7.2f} ms  "
                f"filter/step {row['filter_over_step']:5.2f}",
                file=sys.stderr,
            )
    result = {
        "machine": machine(),
        "backend": backend_name(),
        "compiled": backend_name() == "numba",
        "rows": rows,
        "ratios": {f"{r['n_bars']}/{r['policy']}": r["filter_over_step"] for r in rows},
    }
    emit_json(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
