"""RLlib throughput: env steps/s of the trainer's PPO for each number of env runners (prints JSON).

``python -m benchmarks.bench_rllib --benchmark-runners 1,2 --benchmark-iterations 5`` trains
nothing: for each count it builds the trainer's algorithm (``training.rllib.algorithm``), runs
one warm-up iteration and ``--benchmark-iterations`` timed ones, in the same process and Ray
session. Every other option is the trainer's (``training.rllib.args.RLlibArgs``).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass

from training.core.args_cli import arg, dataclass_parser, parse_given
from training.core.versions import package_versions
from training.rllib.algorithm import build_algorithm
from training.rllib.args import RLlibArgs, RLlibTrainError, validate
from training.rllib.session import RaySession

PROG = "bench_rllib"


@dataclass
class BenchArgs(RLlibArgs):
    """The trainer's arguments plus what to measure."""

    benchmark_runners: str = arg("1,2", "numbers of env runners to measure, e.g. 1,2")
    benchmark_iterations: int = arg(3, "timed iterations per runner count (after one warm-up iteration)")


def parse_runner_counts(text: str) -> list[int]:
    try:
        counts = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        counts = []
    if not counts or min(counts) < 0:
        raise ValueError(f"--benchmark-runners {text!r} is invalid: expected counts such as 1,2")
    return counts


def benchmark(args: RLlibArgs, config, counts: list[int]) -> dict:
    """Env steps/s for each number of env runners: one warm-up iteration, then ``benchmark_iterations`` timed ones.

    ``train_env_steps_per_s`` is end to end (sampling, then the learner's PPO epochs, as in
    training); ``sample_env_steps_per_s`` times one round of parallel sampling alone
    (every runner samples ``train_batch_size / runners`` env steps at once).
    """
    import ray

    load_before = os.getloadavg()
    results = []
    for n in counts:
        algo = build_algorithm(args, config, num_env_runners=n)
        try:
            algo.train()  # warm-up: actor start, first weight sync, torch warm-up
            steps, t0 = 0, time.perf_counter()
            for _ in range(args.benchmark_iterations):
                steps += int(algo.train()["env_runners"]["num_env_steps_sampled"])
            train_s = time.perf_counter() - t0
            per_runner = max(1, args.train_batch_size // max(n, 1))

            def sample(runner, n_steps=per_runner):
                return sum(len(e) for e in runner.sample(num_timesteps=n_steps))

            t0 = time.perf_counter()
            group = algo.env_runner_group
            foreach = getattr(group, "foreach_env_runner", None) or group.foreach_worker  # Ray 2.40
            sampled = foreach(sample, local_env_runner=n == 0)
            sample_s = time.perf_counter() - t0
        finally:
            algo.stop()
        results.append(
            {
                "num_env_runners": n,
                "iterations": args.benchmark_iterations,
                "env_steps": steps,
                "seconds": round(train_s, 2),
                "train_env_steps_per_s": round(steps / train_s, 1),
                "seconds_per_iteration": round(train_s / args.benchmark_iterations, 2),
                "sample_env_steps": int(sum(sampled)),
                "sample_env_steps_per_s": round(sum(sampled) / sample_s, 1),
            }
        )
        print(json.dumps(results[-1]), file=sys.stderr, flush=True)
    base = results[0]
    for r in results:
        r["train_speedup"] = round(r["train_env_steps_per_s"] / base["train_env_steps_per_s"], 2)
        r["sample_speedup"] = round(r["sample_env_steps_per_s"] / base["sample_env_steps_per_s"], 2)
    return {
        "command": " ".join(["python -m benchmarks.bench_rllib", *sys.argv[1:]]) if sys.argv and sys.argv[0] else None,
        "env": {"scenario": config.scenario, "n_bars": config.n_bars, "max_cycles": config.max_cycles},
        "train_batch_size": args.train_batch_size,
        "num_envs_per_env_runner": args.num_envs_per_env_runner,
        "ray_cpus": ray.cluster_resources().get("CPU"),
        "machine_cpus": os.cpu_count(),
        "load_average_before": [round(x, 2) for x in load_before],  # other work on the machine meanwhile
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "versions": package_versions("ray"),
        "results": results,
    }


def main(argv=None) -> int:
    parser = dataclass_parser(BenchArgs, PROG, __doc__.splitlines()[0])
    args, _ = parse_given(BenchArgs, parser, argv)
    try:
        counts = parse_runner_counts(args.benchmark_runners)
        if args.benchmark_iterations < 1:
            raise ValueError(f"--benchmark-iterations={args.benchmark_iterations} is invalid: must be >= 1")
        config = validate(args)
        with RaySession(args.address, args.num_cpus):
            print(json.dumps(benchmark(args, config, counts), indent=2))
    except (ValueError, RLlibTrainError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
