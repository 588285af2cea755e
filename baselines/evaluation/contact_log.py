"""Log every contact of one expert episode: which pair, when, after which commands, and the rest clearance.

    python -m baselines.evaluation.contact_log --n-bars 30 --seed 9301 --barrier centreline
    python -m baselines.evaluation.contact_log --n-bars 30 --seed 9301 --barrier clearance

Runs the policy on ``barswarm_env.sizing.sized_kwargs(N)`` (every neighbour
observed) with the chosen barrier and ``--env KEY=VALUE`` overrides. For each new
contact it prints the step, the pair, their segment distance d and clearance
d - 2 r at the control step before, and both bars' actions in that step; at the
end, the closest pair and its clearance.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from barswarm_env import barswarm_v0
from barswarm_env.overrides import parse_env_overrides
from barswarm_env.sizing import sized_kwargs
from baselines.policies import POLICIES, make_policy


def contact_log(n_bars: int, seed: int, barrier: str, overrides: dict, policy_name: str = "expert", out=sys.stdout):
    """Run one episode, print its contacts; return (contacts, closest distance, clearance) at the end."""
    env = barswarm_v0.parallel_env(**{**sized_kwargs(n_bars, barrier=barrier), **overrides})
    base, cfg = env.unwrapped, env.unwrapped.config
    policy = make_policy(policy_name, env, seed)
    obs, _ = env.reset(seed=seed)
    contacts, step = 0, 0
    while env.agents:
        actions = policy(obs)
        before = base.distance_matrix
        obs, *_ = env.step(actions)
        step += 1
        for i, j in base._world.step_events:
            contacts += 1
            d = before[i, j]
            print(
                f"step {step:4d} (t = {step * cfg.dt:5.2f} s) contact bar_{i}-bar_{j}: d before {d:.4f} m, "
                f"clearance {d - 2 * cfg.bar_radius:+.4f} m, actions {np.round(actions[f'bar_{i}'], 3)} "
                f"and {np.round(actions[f'bar_{j}'], 3)}",
                file=out,
            )
    d = base.distance_matrix
    iu = np.triu_indices(cfg.n_bars, 1)
    k = int(np.argmin(d[iu]))
    closest = float(d[iu][k])
    m = base.swarm_metrics()
    print(
        f"N = {cfg.n_bars}, seed {seed}, barrier {cfg.barrier}, {cfg.n_slots} slots: "
        f"{contacts} contacts in {step} steps; "
        f"at the end closest pair bar_{iu[0][k]}-bar_{iu[1][k]} d = {closest:.4f} m "
        f"(clearance {closest - 2 * cfg.bar_radius:+.4f} m), diameter {m['diameter']:.3f} m",
        file=out,
    )
    return contacts, closest, closest - 2 * cfg.bar_radius


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.evaluation.contact_log", description=__doc__.splitlines()[0])
    p.add_argument("--n-bars", type=int, default=30)
    p.add_argument("--seed", type=int, default=9301)
    p.add_argument("--barrier", default="centreline", help="centreline (the paper's) | clearance")
    p.add_argument("--policy", default="expert", help=f"one of {', '.join(POLICIES)}")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="any config field, repeatable")
    args = p.parse_args(argv)
    try:
        overrides = parse_env_overrides(args.env)
        if args.policy not in POLICIES:
            raise ValueError(f"unknown policy {args.policy!r}: choose from {', '.join(POLICIES)}")
        barswarm_v0.parallel_env(**{**sized_kwargs(args.n_bars, barrier=args.barrier), **overrides})
    except (ValueError, TypeError) as exc:
        print(f"contact_log: error: {exc}", file=sys.stderr)
        return 2
    contact_log(args.n_bars, args.seed, args.barrier, overrides, args.policy)
    return 0


if __name__ == "__main__":
    sys.exit(main())
