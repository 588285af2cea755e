"""Scale-out training on Ray RLlib: one PPO policy shared by every bar (``python -m training.rllib_train``).

Console script ``barswarm-rllib``; needs the ``rllib`` extra (``pip install -e ".[rllib]"``).
Every option is a field of ``RLlibArgs`` (``training.rllib.args``; ``--help`` lists
them). The env is registered with Ray as ``barswarm_v0``:
``ParallelPettingZooEnv(barswarm_v0.parallel_env(**env_config))``, and every bar maps
to the one RLModule ``shared`` (parameter sharing, as in the SB3 path). RLlib's
default API stack of the installed Ray is used (the new one: RLModule, Learner,
EnvRunner, ConnectorV2).

Ray: ``--address`` joins a running cluster (``auto``: the one ``ray start`` set up on
this node); without it a local Ray with this machine's CPUs is started and shut down
at the end. A caller that has already called ``ray.init`` keeps its session.

A run directory ``--out DIR`` receives:

* ``config.json``: env config, observation layout, hyperparameters, package versions,
  seeds, the checkpoints written (what ``training.rllib.policy`` and
  ``training.compare`` rebuild the env from; a copy sits in every checkpoint);
* ``checkpoints/iter_<K>/``: RLlib checkpoints (``Algorithm.save_to_path``) every
  ``--checkpoint-freq`` iterations and after the last one;
* ``metrics.csv``: one row per iteration: env steps sampled, seconds, env steps/s,
  mean episode return, and the swarm metrics of the training episodes (J reduction,
  final diameter, collisions, steps in contact, final polar order, J_0 - J_end), reported by
  ``SwarmMetricsCallback`` from ``swarm_metrics()`` at the end of each episode and
  averaged like RLlib's ``episode_return_mean``: over the episodes that ended in the
  iteration (Ray 2.60 restarts the mean at every iteration; NaN when none ended), at
  most ``--metrics-window`` of them.

Seeds: every training episode starts from its own env seed. With K env runners of M
sub-envs each (K = 0: the driver samples), sub-env copy ``c = (runner - 1) * M + i``
starts its episode ``e`` from ``base + c + e * max(K, 1) * M`` (``training.core.seeds``,
``training.rllib.env``); ``base`` is ``(--seed + 1) * 1e6`` and, for a resumed segment,
the seed after the last one of the segments before. ``config.json["training_seeds"]
["rollouts"]`` holds each segment's [first, last] seed.

An env step is one step of the whole swarm (N agent transitions). The throughput
benchmark (env steps/s per number of env runners) is ``python -m benchmarks.bench_rllib``.

This module is the command line; the parts live in small modules: ``rllib_args``
(options, checks), ``rllib_algorithm`` (env registration, PPO config, seeds),
``rllib_callbacks`` (swarm metrics, per-episode seeds), ``rllib_record`` (config.json,
checkpoints), ``rllib_metrics`` (metrics.csv), ``rllib_session`` (Ray session, SIGINT),
``rllib_loop`` (plan and training loop; the plan is shared with SB3, ``training.core.run_plan``).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from ..core.run_dir import CONFIG_NAME, clear_run
from .algorithm import (  # noqa: F401  (the trainer's names, importable from here as before)
    ENV_NAME,
    POLICY_ID,
    build_algorithm,
    first_seeds,
    hyperparameters,
    ppo_config,
    register,
    segment_seed,
    shared_policy,
)
from .args import (  # noqa: F401
    PROG,
    RESUME_OVERRIDES,
    RUN_FILES,
    RLlibArgs,
    RLlibInterrupted,
    RLlibTrainError,
    build_parser,
    env_kwargs,
    parse_args,
    parse_command,
    validate,
)
from .loop import TRAINER, RunResult, prepare, train  # noqa: F401
from .metrics import METRICS_FIELDS, METRICS_NAME, SWARM_METRICS, format_row, iteration_row  # noqa: F401
from .record import CHECKPOINT_DIR, LIBRARY, run_config, save_checkpoint  # noqa: F401
from .session import RaySession, StopRequest, probe_address  # noqa: F401

BENCHMARK_FLAGS = ("--benchmark-runners", "--benchmark-iterations")


def moved_benchmark(argv) -> None:
    """The throughput benchmark left the trainer: say where it went (one line, exit status 2)."""
    if any(a.split("=")[0] in BENCHMARK_FLAGS for a in argv):
        print(
            f"{PROG}: error: the benchmark moved: python -m benchmarks.bench_rllib --benchmark-runners ... "
            "(same options)",
            file=sys.stderr,
        )
        raise SystemExit(2)


def require_ray() -> None:
    if importlib.util.find_spec("ray") is None:
        raise RLlibTrainError('Ray RLlib is not installed: pip install -e ".[rllib]"')


def main(argv=None) -> int:
    moved_benchmark(sys.argv[1:] if argv is None else argv)
    args, given = parse_command(argv)
    try:
        plan = prepare(args, given)
        args, config = plan.args, plan.config
        require_ray()
        with RaySession(args.address, args.num_cpus):
            if args.overwrite and not args.resume:
                clear_run(Path(args.out), RUN_FILES)
            algo = build_algorithm(args, config, seed=segment_seed(args, plan.saved))
            try:
                result = train(args, config, algo, plan)
            finally:
                algo.stop()
    except RLlibTrainError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except RLlibInterrupted as exc:
        print(f"{PROG}: {exc}; continue with --resume", file=sys.stderr)
        return 130  # the shell's code for SIGINT
    except KeyboardInterrupt:  # the second Ctrl-C: no checkpoint of the running iteration
        print(f"{PROG}: aborted; --resume continues from the latest checkpoint", file=sys.stderr)
        return 130
    last = result.rows[-1]
    print(
        f"trained {last['iteration']} iterations, {last['env_steps_total']} env steps "
        f"({last['env_steps_total'] * config.n_bars} agent steps); wrote {result.out / CONFIG_NAME}, "
        f"{result.out / METRICS_NAME}, checkpoint {result.checkpoint}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
