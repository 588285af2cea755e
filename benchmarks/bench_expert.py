"""Cost of the expert's own computation against the env's step, at every neighbour observed.

For each N it builds ``barswarm_env.sizing.sized_kwargs(N)`` (complete graph, N - 1
slots, clearance barrier), rolls the expert out recording its observations and
actions, timing the policy call alone; then replays the very same actions from
the same reset, timing ``env.step`` alone (interleaving the two would charge
each with the other's cache pollution). The ratio policy / step is the number
to watch (issue 25's targets: at most 1 at N = 10, at most 0.5 at N = 100 with 99 slots).
Each size runs on every backend of ``--backends``: ``numba`` (the compiled env kernels
and the compiled expert, ``baselines.law_kernel``) and ``numpy`` (``BARSWARM_BACKEND=numpy``:
the numpy reference of both, what an install without numba runs). Times are CPU time of
this process (``time.process_time``), so that other programs on a busy machine do
not enter the ratio (both parts are single-threaded).

    python -m benchmarks.bench_expert                 # N = 10, 30, 100, both backends
    python -m benchmarks.bench_expert --sizes 10,100 --backends numpy --out expert.json

Prints one line per size and backend, then the JSON (also written to --out): ``ratios`` maps
``"<backend>/n<N>"`` to policy / step, ``numpy_over_numba`` maps ``"n<N>"`` to the numpy path's
policy and step times over the compiled path's (both backends run), and ``targets`` lists issue 25's
ratios this run measured, each with its bound and whether it is met. The compiled rows of the
sized scenario also carry ``floor_us``: the library calls of the compiled law's exact mode (the numpy
reference's ``atan2``, ``hypot``, ``sin``, ``cos`` per slot; ``law_kernel.law_velocities``, ``exact=True``),
alone (``benchmarks.library_floor``), and ``floor_over_step``: what that mode cannot go below. The
default mode (the one timed) makes none of them per slot. ``--scenario orchard_aggregate`` (or
``orchard_transit``) times the orchard expert on that preset with N bars instead; ``--embodiment unicycle``
the unicycle expert (the bar law and its conversion to robot actions). Never asserts.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

import numpy as np

from barswarm_env import barswarm_v0, kernels
from barswarm_env.sizing import sized_kwargs
from barswarm_env.snapshot import BACKEND_ENV_VAR
from baselines.policies import make_policy

from .action_plan import record_plan, replay_seconds
from .library_floor import library_calls
from .report import emit_json, machine

FULL_SIZES = (10, 30, 100)
QUICK_SIZES = (3, 10)
BACKENDS = ("numba", "numpy")
#: ``--scenario`` choices: the sized paper simulation (the default), or an orchard preset at N bars
#: (its own layout and observed slots; the expert is then ``OrchardExpertPolicy``).
SCENARIOS = ("sized", "orchard_aggregate", "orchard_transit")
EMBODIMENTS = ("bar", "unicycle")
#: Issue 25's bounds on the ratios this script measures: (name, key in ``ratios`` or ``numpy_over_numba``, bound).
TARGETS = (
    ("expert / step, N = 10 complete, compiled", "numba/n10", 1.0),
    ("expert / step, N = 100 complete (99 slots), compiled", "numba/n100", 0.5),
    ("expert numpy / compiled, N = 10", "n10", 3.0),
)


def env_kwargs(n: int, scenario: str, embodiment: str = "bar") -> dict:
    """The env keywords of one row: ``sized_kwargs(n)``, or the orchard preset ``scenario`` with n bars."""
    base = sized_kwargs(n) if scenario == "sized" else {"scenario": scenario, "n_bars": n}
    return {**base, "embodiment": embodiment, "max_cycles": 10**9}


@contextlib.contextmanager
def backend(name: str):
    """Env and expert built inside run on backend ``name`` (``BARSWARM_BACKEND``), restored after."""
    old = os.environ.get(BACKEND_ENV_VAR)
    os.environ[BACKEND_ENV_VAR] = name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(BACKEND_ENV_VAR, None)
        else:
            os.environ[BACKEND_ENV_VAR] = old


def bench_size(
    n: int,
    steps: int,
    warmup: int = 5,
    policy_name: str = "expert",
    backend_name: str = "numba",
    scenario="sized",
    embodiment="bar",
) -> dict:
    with backend(backend_name):
        env = barswarm_v0.parallel_env(**env_kwargs(n, scenario, embodiment))
        policy = make_policy(policy_name, env, seed=0)
        plan, policy_time = record_plan(env, policy, lambda k, _: k < steps, time.process_time, warmup)
        env_time = replay_seconds(env, plan, time.process_time)
        floored = backend_name == "numba" and scenario == "sized" and embodiment == "bar"
        floor = library_floor_seconds(env, plan) if floored else None
        env.close()
    extra = {} if floor is None else {"floor_us": 1e6 * floor / steps, "floor_over_step": floor / env_time}
    return {
        "n_bars": n,
        "scenario": scenario,
        "embodiment": embodiment,
        "backend": backend_name,
        "slots": env.unwrapped.config.n_slots,
        "policy": policy_name,
        "steps": steps,
        "policy_us": 1e6 * policy_time / steps,
        "step_us": 1e6 * env_time / steps,
        "policy_over_step": policy_time / env_time,
        **extra,
    }


def library_floor_seconds(env, plan) -> float:
    """CPU seconds of ``library_calls`` on the observations the expert saw along ``plan`` (the env reset to its
    start), each observation once (the policy's time covers each once too)."""
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    seen = []
    for act in plan:
        seen.append(np.array([obs[a] for a in base.agents], dtype=float))
        obs, *_ = env.step(act)
    fields, n_slots = base.obs_layout.kernel_fields, base.obs_layout.n_slots
    library_calls(seen[0], fields, n_slots)  # compiled (or loaded from the cache) outside the timing
    t0 = time.process_time()
    for o in seen:
        library_calls(o, fields, n_slots)
    return time.process_time() - t0


def summary(rows) -> dict:
    """``ratios``, ``numpy_over_numba`` and ``targets`` of the JSON (see the module docstring)."""
    ratios = {f"{r['backend']}/n{r['n_bars']}": r["policy_over_step"] for r in rows}
    by = {(r["backend"], r["n_bars"]): r for r in rows}
    paths = {
        f"n{n}": {part: by["numpy", n][f"{part}_us"] / r[f"{part}_us"] for part in ("policy", "step")}
        for (b, n), r in by.items()
        if b == "numba" and ("numpy", n) in by
    }
    measured = {**ratios, **{key: value["policy"] for key, value in paths.items()}}
    targets = [
        {"ratio": name, "value": measured[key], "target": bound, "met": measured[key] <= bound}
        for name, key, bound in TARGETS
        if key in measured and (rows[0]["scenario"], rows[0]["embodiment"]) == ("sized", "bar")
    ]
    return {"ratios": ratios, "numpy_over_numba": paths, "targets": targets}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench_expert", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=f"sizes {QUICK_SIZES}, few steps (a smoke test)")
    p.add_argument("--sizes", default=None, help=f"comma-separated N (default: {','.join(map(str, FULL_SIZES))})")
    p.add_argument("--steps", type=int, default=None, help="timed steps per size (default 200, quick 10)")
    p.add_argument(
        "--backends", default=None, help=f"comma-separated, from {','.join(BACKENDS)} (default: those installed)"
    )
    p.add_argument("--scenario", default="sized", help=f"one of {', '.join(SCENARIOS)} (default sized)")
    p.add_argument("--embodiment", default="bar", help=f"one of {', '.join(EMBODIMENTS)} (default bar)")
    p.add_argument("--out", default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    try:
        text = args.sizes or ",".join(map(str, QUICK_SIZES if args.quick else FULL_SIZES))
        steps = args.steps if args.steps is not None else (10 if args.quick else 200)
        sizes = [int(s) for s in text.split(",")] if all(s.strip().isdigit() for s in text.split(",")) else [0]
        if steps < 1 or any(n < 2 for n in sizes):
            raise ValueError(f"--sizes {text!r} / --steps {steps} are invalid: need N >= 2 and steps >= 1")
        installed = BACKENDS if kernels.AVAILABLE else BACKENDS[1:]
        backends = installed if args.backends is None else tuple(args.backends.split(","))
        if args.embodiment not in EMBODIMENTS:
            raise ValueError(f"--embodiment {args.embodiment!r} is invalid: choose from {', '.join(EMBODIMENTS)}")
        if args.scenario not in SCENARIOS:
            raise ValueError(f"--scenario {args.scenario!r} is invalid: choose from {', '.join(SCENARIOS)}")
        if not backends or any(b not in installed for b in backends):
            raise ValueError(f"--backends {args.backends!r} is invalid: choose from {','.join(installed)}")
    except ValueError as exc:
        print(f"bench_expert: error: {exc}", file=sys.stderr)
        return 2
    rows = []
    for n in sizes:
        for name in backends:
            row = bench_size(n, steps, backend_name=name, scenario=args.scenario, embodiment=args.embodiment)
            rows.append(row)
            floor = f"  exact-mode floor/step {row['floor_over_step']:5.2f}" if "floor_us" in row else ""
            print(
                f"N={n:4d} slots={row['slots']:3d} {name:>5}  policy {row['policy_us'] / 1e3:8.2f} ms  "
                f"step {row['step_us'] / 1e3:7.2f} ms  policy/step {row['policy_over_step']:5.2f}{floor}",
                file=sys.stderr,
            )
    result = {"machine": machine(), "compiled": kernels.AVAILABLE, "rows": rows, **summary(rows)}
    for t in result["targets"]:
        print(f"{t['ratio']}: {t['value']:.2f} (target <= {t['target']}): {'met' if t['met'] else 'NOT met'}",
              file=sys.stderr)  # fmt: skip
    emit_json(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
