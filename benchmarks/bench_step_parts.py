"""Where one env step's time goes beyond the physics: each part of ``step`` / ``step_array`` timed alone.

On a live episode (random actions in [-1, 1], spawn square 6 m * sqrt(N / 10)), each part is
called ``--reps`` times in a loop and timed in process CPU time: the whole ``env.step`` (dict
API) and ``step_array``, then the pymunk world's ``advance``, the state read and snapshot
(``_refresh``), the aggregation record (``_record_spread``), the action checks (and, where the
backend has it, the step's compiled out-of-bounds test ``backend.clipped``) and the dicts ``step``
returns. The parts are private methods of the env: this is a profiling aid, and its
numbers do not add up exactly (each part runs hot in its own loop).

    python -m benchmarks.bench_step_parts --topology proximity --n 10
    (cd OTHER_CHECKOUT && PYTHONPATH=. python /path/to/benchmarks/bench_step_parts.py)  # another checkout

Prints the JSON. Never asserts.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np


def parts(topology: str, n: int, reps: int) -> dict:
    from barswarm_env import barswarm_v0
    from barswarm_env.actions import action_array, stack_actions, warn_out_of_bounds

    warnings.simplefilter("ignore")
    env = barswarm_v0.parallel_env(n_bars=n, spawn_size=6.0 * (n / 10) ** 0.5, topology=topology, max_cycles=10**9)
    base = env.unwrapped
    env.reset(seed=0)
    size = base.action_space(base.agents[0]).shape[0]
    acts = np.random.default_rng(0).uniform(-1, 1, (reps, n, size)).astype(np.float32)
    dicts = [dict(zip(base.agents, a)) for a in acts]
    for a in acts[:50]:  # warm-up (compilation, caches)
        base.step_array(a)

    def timed(fn) -> float:
        t0 = time.process_time()
        for k in range(reps):
            fn(k)
        return round((time.process_time() - t0) / reps * 1e6, 2)

    act64, obs, rew, agents = acts[0].astype(float), base._swarm.snap.obs, np.zeros(n), base.agents
    clipped = getattr(base._backend, "clipped", None)  # the step's out-of-bounds test (older checkouts: none)
    extra = {} if clipped is None else {"backend.clipped": timed(lambda k: clipped(act64, -1.0, 1.0))}
    return {
        "topology": topology,
        "n_bars": n,
        "env.step": timed(lambda k: env.step(dicts[k])),
        "step_array": timed(lambda k: base.step_array(acts[k])),
        "world.advance": timed(lambda k: base._world.advance()),
        "_refresh": timed(lambda k: base._refresh()),
        "world.state": timed(lambda k: base._world.state()),
        "_record_spread": timed(lambda k: base._record_spread()),
        "stack_actions": timed(lambda k: stack_actions(dicts[k], agents, size)),
        "action_array": timed(lambda k: action_array(acts[k], agents, size)),
        "warn_out_of_bounds": timed(lambda k: warn_out_of_bounds(act64, agents)),
        **extra,
        "step_dicts": timed(
            lambda k: (
                dict(zip(agents, obs)), dict(zip(agents, rew.tolist())), dict.fromkeys(agents, False),
                dict.fromkeys(agents, False), {a: {"new_contacts": 0, "new_static_contacts": 0} for a in agents},
            )
        ),  # fmt: skip
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--topology", default="complete,proximity", help="comma-separated (default both)")
    p.add_argument("--n", type=int, default=10, help="bars (default 10)")
    p.add_argument("--reps", type=int, default=2000, help="calls per part (default 2000)")
    args = p.parse_args(argv)
    topologies = args.topology.split(",")
    if args.n < 2 or args.reps < 60 or any(t not in ("complete", "proximity") for t in topologies):
        print(f"bench_step_parts: error: --n {args.n} / --reps {args.reps} / --topology {args.topology!r} are "
              "invalid: need n >= 2, reps >= 60, topologies complete or proximity", file=sys.stderr)  # fmt: skip
        return 2
    print(json.dumps({"rows": [parts(t, args.n, args.reps) for t in topologies]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
