"""PPO rollout collection speed: the native parameter-sharing VecEnv against the SuperSuit route.

Both present M copies x N bars as one SB3 VecEnv; the same PPO (same network) collects
the same number of rollout steps through each, timed by ``collect_rollouts`` alone
(no gradient steps). Prints a table, then JSON (also written to --out). Never asserts.

    python -m benchmarks.bench_adapter
"""

from __future__ import annotations

import argparse
import sys
import time

from .report import emit_json


def collect_speed(make_env, n_steps: int, repeats: int) -> dict:
    from stable_baselines3 import PPO

    venv = make_env()
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=n_steps, n_epochs=1, seed=0, device="cpu")
    _, callback = model._setup_learn(total_timesteps=10**9, callback=None)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=n_steps)  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=n_steps)
        best = min(best, time.perf_counter() - t0)
    venv.close()
    slots = model.env.num_envs
    return {"slots": slots, "seconds": best, "agent_steps_per_s": n_steps * slots / best}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-envs", type=int, default=4, help="copies M of the env")
    p.add_argument("--n-bars", type=int, default=10)
    p.add_argument("--n-steps", type=int, default=256, help="rollout steps per slot")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    import torch

    from training.vec_env import BarSwarmVecEnv, make_supersuit_vec_env

    torch.set_num_threads(1)  # one core per process: 2-core machine, no oversubscription

    kwargs = {"n_bars": args.n_bars, "max_cycles": 500}
    native = collect_speed(lambda: BarSwarmVecEnv(n_envs=args.n_envs, seed=0, **kwargs), args.n_steps, args.repeats)
    supersuit = collect_speed(
        lambda: make_supersuit_vec_env(n_envs=args.n_envs, seed=0, **kwargs), args.n_steps, args.repeats
    )
    result = {
        "config": vars(args),
        "native": native,
        "supersuit": supersuit,
        "native_over_supersuit": native["agent_steps_per_s"] / supersuit["agent_steps_per_s"],
    }
    print(f"{'route':>10} {'slots':>6} {'agent-steps/s':>14}")
    for name in ("native", "supersuit"):
        print(f"{name:>10} {result[name]['slots']:>6} {result[name]['agent_steps_per_s']:>14,.0f}")
    print(f"native_over_supersuit: {result['native_over_supersuit']:.2f}")
    emit_json(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
