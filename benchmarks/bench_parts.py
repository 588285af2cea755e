"""Costs of the parts the README's Performance section names, each against what it replaced.

* reset: the spawn sampler with the compiled distance test against the numpy one;
* substep: ``physics_stepper`` (chipmunk's ``cpSpaceStep``) against ``Space.step``;
* handshake: one step signalled to a worker process through ``StepSignal`` (shared
  counters) against one pipe round trip;
* worker start: building ``BarSwarmVecEnv(n_workers=1)`` against ``n_workers=0``.

Prints a table, then JSON (also written to --out). Never asserts.

    python -m benchmarks.bench_parts
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .report import emit_json, machine


def best_per_call(fn, calls: int, repeats: int = 3) -> float:
    """Seconds per call of ``fn()``, best of ``repeats`` runs of ``calls`` calls."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def reset_costs(draws: int) -> dict:
    from barswarm_env import kernels, make_config
    from barswarm_env.scenarios import first_clear_numpy, sample_poses

    cfg = make_config(scenario="paper_simulation")
    out = {}
    for name, test in (("numpy", first_clear_numpy), ("compiled", kernels.first_clear)):
        rng = np.random.default_rng(0)
        sample_poses(cfg, rng, test)  # compile / warm up
        out[f"sample_poses_{name}_ms"] = 1e3 * best_per_call(lambda t=test, r=rng: sample_poses(cfg, r, t), draws)
    return out


def substep_costs(calls: int) -> dict:
    from barswarm_env import make_config
    from barswarm_env.physics import make_world
    from barswarm_env.scenarios import sample_poses

    cfg = make_config(scenario="paper_simulation")
    world = make_world(cfg)
    world.set_poses(sample_poses(cfg, np.random.default_rng(0)))
    h = cfg.physics_dt
    return {
        "space_step_us": 1e6 * best_per_call(lambda: world.space.step(h), calls),
        "physics_stepper_us": 1e6 * best_per_call(lambda: world.physics_step(h), calls),
    }


def _echo(conn) -> None:
    """Worker of the pipe handshake: send back what arrives until None."""
    while (message := conn.recv()) is not None:
        conn.send(message)


def _signalled(step_signal, conn, rounds: int) -> None:
    """Worker of the counter handshake: finish each of ``rounds`` posted steps at once.

    As ``training.sb3.copy_group._serve`` does, a ``False`` from ``wait_go`` is a message (here
    only ever a wake-up: one that woke the worker from its sleep on the pipe stays unread
    while the worker takes the step it announced): read it and wait again, without counting
    a round. Counting it (under load, when workers fall asleep) would make the worker exit before
    the last step, and the training side report it dead with exit code 0.
    """
    last = done = 0
    while done < rounds:
        if not step_signal.wait_go(last, conn):
            conn.recv()
            continue
        last = step_signal.go
        step_signal.finish(last, False)
        done += 1


def handshake_costs(rounds: int) -> dict:
    from training.sb3.copy_group import StepSignal, worker_context

    ctx = worker_context()
    here, there = ctx.Pipe()
    echo = ctx.Process(target=_echo, args=(there,), daemon=True)
    echo.start()
    for _ in range(100):
        here.send(1), here.recv()
    t0 = time.perf_counter()
    for _ in range(rounds):
        here.send(1)
        here.recv()
    pipe = (time.perf_counter() - t0) / rounds
    here.send(None)
    echo.join()
    step_signal = StepSignal(ctx)
    here, there = ctx.Pipe()
    worker = ctx.Process(target=_signalled, args=(step_signal, there, rounds + 100), daemon=True)
    worker.start()
    for step in range(1, 101):
        step_signal.post(step, here)
        step_signal.wait_done(step, worker)
    t0 = time.perf_counter()
    for step in range(101, rounds + 101):
        step_signal.post(step, here)
        step_signal.wait_done(step, worker)
    counters = (time.perf_counter() - t0) / rounds
    worker.join()
    return {"pipe_round_trip_us": 1e6 * pipe, "step_signal_round_trip_us": 1e6 * counters}


def worker_start_costs() -> dict:
    from training.sb3.vec_env import BarSwarmVecEnv

    out = {}
    for workers in (0, 1):
        t0 = time.perf_counter()
        venv = BarSwarmVecEnv(n_envs=2, seed=0, n_workers=workers, scenario="paper_simulation")
        venv.reset()
        out[f"vec_env_start_{workers}_workers_s"] = time.perf_counter() - t0
        venv.close()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="few calls (for tests)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    draws, calls, rounds = (3, 50, 50) if args.quick else (200, 20000, 5000)
    start = worker_start_costs()  # first: it includes starting the forkserver, as a first worker does
    parts = {**reset_costs(draws), **substep_costs(calls), **handshake_costs(rounds), **start}
    result = {"machine": machine(), "parts": parts}
    result["ratios"] = {
        "reset_numpy_over_compiled": parts["sample_poses_numpy_ms"] / parts["sample_poses_compiled_ms"],
        "space_step_over_stepper": parts["space_step_us"] / parts["physics_stepper_us"],
        "pipe_over_step_signal": parts["pipe_round_trip_us"] / parts["step_signal_round_trip_us"],
    }
    for key, value in {**parts, **result["ratios"]}.items():
        print(f"{key:>36}: {value:10.3f}")
    emit_json(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
