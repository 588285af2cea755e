"""Scale-out training on Ray RLlib: one PPO policy shared by every bar (``python -m training.rllib_train``).

Console script ``barswarm-rllib``; needs the ``rllib`` extra (``pip install -e ".[rllib]"``).
Every option is a field of ``RLlibArgs`` below (one docstring per field; ``--help``
lists them). The env is registered with Ray as ``barswarm_v0``:
``ParallelPettingZooEnv(barswarm_v0.parallel_env(**env_config))``, and every bar maps
to the one RLModule ``shared`` (parameter sharing, as in the SB3 path). RLlib's
default API stack of the installed Ray is used (the new one: RLModule, Learner,
EnvRunner, ConnectorV2).

Ray: ``--address`` joins a running cluster (``auto``: the one ``ray start`` set up on
this node); without it a local Ray with this machine's CPUs is started and shut down
at the end. A caller that has already called ``ray.init`` keeps its session.

A run directory ``--out DIR`` receives:

* ``config.json``: env config, observation layout, hyperparameters, package versions,
  seeds, the checkpoints written (what ``training.rllib_policy`` and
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
starts its episode ``e`` from ``base + c + e * max(K, 1) * M`` (``training.seeds``,
``training.rllib_env``); ``base`` is ``(--seed + 1) * 1e6`` and, for a resumed segment,
the seed after the last one of the segments before. ``config.json["training_seeds"]
["rollouts"]`` holds each segment's [first, last] seed.

An env step is one step of the whole swarm (N agent transitions). ``--benchmark-runners
1,2`` trains nothing: it measures env steps/s for each number of env runners in turn,
in the same process and Ray session, and prints JSON.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .args_cli import dataclass_parser, parse_given
from .run_dir import CONFIG_NAME, check_fresh, clear_run, read_saved, resumed_args, write_json
from .seeds import rllib_n_slots, train_seed_base
from .versions import package_versions

#: Name of the env in Ray's registry, and the id of the RLModule every bar maps to.
ENV_NAME = "barswarm_v0"
POLICY_ID = "shared"
METRICS_NAME = "metrics.csv"
CHECKPOINT_DIR = "checkpoints"
#: ``config.json["library"]`` of an RLlib run (``training.rllib_policy`` dispatches on it).
LIBRARY = "rllib"

#: Swarm metrics of a training episode, as logged under ``env_runners/swarm/<name>``.
SWARM_METRICS = (
    "j_reduction",
    "final_diameter",
    "collisions",
    "steps_in_contact",
    "final_polar_order",
    "lyapunov_drop",
)
METRICS_FIELDS = (
    "iteration",
    "env_steps",
    "env_steps_total",
    "agent_steps",
    "seconds",
    "env_steps_per_s",
    "episodes",
    "episode_return_mean",
    "agent_return_mean",
    *SWARM_METRICS,
)


@dataclass
class RLlibArgs:
    """Arguments of ``training.rllib_train`` (defaults: iterations of a few seconds on 2 CPU cores)."""

    iterations: int = 20
    """training iterations (each: sample --train-batch-size env steps, then PPO epochs over them)"""
    num_env_runners: int = 1
    """Ray actors that sample episodes in parallel (0: sample in the driver process)"""
    num_envs_per_env_runner: int = 1
    """env copies stepped together (vectorised) inside each env runner"""
    address: str | None = None
    """Ray cluster to join, e.g. auto or HEAD_IP:6379 (default: start a local Ray)"""
    num_cpus: int | None = None
    """CPUs of the local Ray (default: this machine's); ignored with --address"""
    out: str = "runs/rllib"
    """run directory: config.json, checkpoints/, metrics.csv"""
    scenario: str = "paper_simulation"
    """env scenario preset (paper_simulation: the paper's 10 bars in a 6 m square)"""
    n_bars: int | None = None
    """override the scenario's number of bars"""
    env: list[str] = field(default_factory=list)
    """any env config field as KEY=VALUE (repeatable), e.g. --env max_cycles=300"""
    seed: int = 0
    """seed of torch/numpy and of the training episodes (env seeds from (seed + 1) * 1e6, as in training.train);
    runs repeat bit for bit only with PYTHONHASHSEED set (RLlib orders agents through Python sets)"""
    train_batch_size: int = 1000
    """env steps sampled per iteration (times N bars agent transitions)"""
    minibatch_size: int = 1000
    """agent transitions per PPO minibatch (RLlib requires <= --train-batch-size)"""
    num_epochs: int = 5
    """PPO epochs over each iteration's batch"""
    lr: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_param: float = 0.2
    """PPO clipping of the probability ratio"""
    entropy_coeff: float = 0.0
    """entropy bonus"""
    hiddens: list[int] = field(default_factory=lambda: [64, 64])
    """hidden layers of the policy and of the (separate) value network, e.g. --hiddens 64 64"""
    checkpoint_freq: int = 10
    """iterations between checkpoints (the last iteration is always checkpointed)"""
    resume: bool = False
    """continue the run in --out from its latest checkpoint, up to --iterations (its other settings come from its
    config.json)"""
    overwrite: bool = False
    """start afresh in an --out that already holds a run, deleting its config.json, metrics.csv and checkpoints"""
    metrics_window: int = 20
    """at most this many episodes are averaged into the episode return and swarm metrics (RLlib's smoothing)"""
    torch_threads: int = 1
    """torch threads of the learner in the driver (1 leaves the other cores to the env runners)"""
    benchmark_runners: str | None = None
    """measure env steps/s for these numbers of env runners, e.g. 1,2 (prints JSON, trains nothing)"""
    benchmark_iterations: int = 3
    """timed iterations per runner count of --benchmark-runners (after one warm-up iteration)"""


#: Options that --resume takes from the command line; the rest come from the run's config.json.
RESUME_OVERRIDES = (
    *("iterations", "out", "resume", "overwrite", "address", "num_cpus", "torch_threads", "checkpoint_freq"),
)
#: What a run writes into --out, as patterns of paths relative to it (training.run_dir; only these are removed by
#: --overwrite). A checkpoint iter_<K>/ is RLlib's own directory tree, removed whole.
RUN_FILES = (r"config\.json(\.tmp)?", r"metrics\.csv", r"checkpoints/iter_\d+/")


class RLlibTrainError(Exception):
    """A user error: printed as one line, exit status 2."""


class RLlibInterrupted(Exception):
    """Training stopped by SIGINT at an iteration boundary, after writing a checkpoint."""


# ------------------------------------------------------------------ command line
def build_parser():
    return dataclass_parser(RLlibArgs, "barswarm-rllib", __doc__.splitlines()[0].split(" (")[0])


def parse_command(argv=None) -> tuple[RLlibArgs, set[str]]:
    """(arguments, names given on the command line)."""
    return parse_given(RLlibArgs, build_parser(), argv)


def parse_args(argv=None) -> RLlibArgs:
    return parse_command(argv)[0]


def env_kwargs(args: RLlibArgs) -> dict:
    from baselines.cli import parse_env_overrides

    kwargs = {"scenario": args.scenario}
    if args.n_bars is not None:
        kwargs["n_bars"] = args.n_bars
    kwargs.update(parse_env_overrides(args.env))
    return kwargs


def parse_runner_counts(text: str) -> list[int]:
    try:
        counts = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        counts = []
    if not counts or min(counts) < 0:
        raise RLlibTrainError(f"--benchmark-runners {text!r} is invalid: expected counts such as 1,2")
    return counts


def validate(args: RLlibArgs):
    """Check the arguments without starting Ray; return the env config. Raises ``RLlibTrainError``."""
    from barswarm_env import make_config

    for name in ("iterations", "num_envs_per_env_runner", "train_batch_size", "minibatch_size", "num_epochs"):
        if getattr(args, name) < 1:
            raise RLlibTrainError(f"--{name.replace('_', '-')}={getattr(args, name)} is invalid: must be >= 1")
    for name in ("checkpoint_freq", "metrics_window", "torch_threads", "benchmark_iterations"):
        if getattr(args, name) < 1:
            raise RLlibTrainError(f"--{name.replace('_', '-')}={getattr(args, name)} is invalid: must be >= 1")
    if args.minibatch_size > args.train_batch_size:
        raise RLlibTrainError(
            f"--minibatch-size={args.minibatch_size} is invalid: RLlib requires <= --train-batch-size "
            f"({args.train_batch_size})"
        )
    if args.num_env_runners < 0 or args.seed < 0:
        raise RLlibTrainError("--num-env-runners and --seed must be >= 0")
    if args.num_cpus is not None and args.num_cpus < 1:
        raise RLlibTrainError(f"--num-cpus={args.num_cpus} is invalid: must be >= 1")
    if not 0 < args.gamma <= 1:
        raise RLlibTrainError(f"--gamma={args.gamma} is invalid: must be in (0, 1]")
    if not args.lr > 0:
        raise RLlibTrainError(f"--lr={args.lr} is invalid: must be > 0")
    if not 0 <= args.gae_lambda <= 1:
        raise RLlibTrainError(f"--gae-lambda={args.gae_lambda} is invalid: must be in [0, 1]")
    if not args.clip_param > 0:
        raise RLlibTrainError(f"--clip-param={args.clip_param} is invalid: must be > 0")
    if args.entropy_coeff < 0:
        raise RLlibTrainError(f"--entropy-coeff={args.entropy_coeff} is invalid: must be >= 0")
    if not args.hiddens or min(args.hiddens) < 1:
        raise RLlibTrainError(f"--hiddens {args.hiddens} is invalid: give positive layer sizes, e.g. 64 64")
    if args.benchmark_runners is not None:
        parse_runner_counts(args.benchmark_runners)
    try:
        return make_config(**env_kwargs(args))
    except (ValueError, TypeError) as exc:
        raise RLlibTrainError(str(exc)) from None


# ----------------------------------------------------------------- env, callbacks
def register() -> None:
    """Register ``barswarm_v0`` with Ray (idempotent; env runners resolve it by name)."""
    from ray.tune.registry import register_env

    from .rllib_env import make_env

    register_env(ENV_NAME, make_env)


def shared_policy(agent_id, episode=None, **kwargs) -> str:
    """Policy mapping: every bar acts with the one shared RLModule."""
    return POLICY_ID


def barswarm_base(env, env_index: int = 0):
    """The ``BarSwarmParallelEnv`` inside what RLlib hands to callbacks (vector env, wrapper, or the env)."""
    envs = getattr(env, "envs", None)
    inner = envs[env_index] if envs is not None else env
    inner = getattr(inner, "unwrapped", inner)
    inner = getattr(inner, "par_env", inner)  # ParallelPettingZooEnv
    return inner.unwrapped


def episode_swarm_metrics(base, j0: float) -> dict[str, float]:
    """The swarm metrics of a finished episode, as in ``baselines.rollout`` (from ``swarm_metrics()``)."""
    m = base.swarm_metrics()
    return {
        "j_reduction": float(1.0 - m["lyapunov"] / j0),
        "final_diameter": float(m["diameter"]),
        "collisions": float(m["collisions"]),
        "steps_in_contact": float(m["steps_in_contact"]),
        "final_polar_order": float(m["polar_order"]),
        # J_0 - J_end: what the potential reward of all bars adds up to, before collision penalties
        "lyapunov_drop": float(j0 - m["lyapunov"]),
    }


class _SwarmMetrics:
    """Logs the swarm metrics of every finished training episode to RLlib's ``env_runners/swarm/*``.

    ``on_episode_start`` remembers J after the reset; ``on_episode_end`` (called before the
    vector env's next-step auto-reset, so the env still holds the final state) reads
    ``swarm_metrics()`` of the underlying parallel env. Averaged over the same episodes
    as RLlib's ``episode_return_mean``.
    """

    def on_environment_created(self, *, env_runner=None, env=None, **kwargs) -> None:
        from .rllib_env import assign_seeds

        if env_runner is not None and env is not None:
            assign_seeds(env_runner, env)  # every episode of every sub-env on its own seed (training.seeds)
        # Seed the runner's random, numpy and torch again once its env exists: with Ray 2.40 the
        # exploration noise of two runs of the same seed differed without this (tested).
        seed = getattr(getattr(env_runner, "config", None), "seed", None)
        if seed is not None:
            import random

            import numpy as np
            import torch

            seed = int(seed + (getattr(env_runner, "worker_index", 0) or 0))
            random.seed(seed)
            np.random.seed(seed)
            torch.manual_seed(seed)

    def on_episode_start(self, *, episode, env=None, env_index=0, **kwargs) -> None:
        # one callback object per env runner, one ongoing episode per sub-env
        # (kept here rather than in episode.custom_data, which Ray 2.40 lacks)
        if not hasattr(self, "_j0"):
            self._j0 = {}
        self._j0[env_index] = float(barswarm_base(env, env_index).swarm_metrics()["lyapunov"])

    def on_episode_end(self, *, episode, env=None, env_index=0, metrics_logger=None, env_runner=None, **kwargs):
        j0 = getattr(self, "_j0", {}).pop(env_index, None)
        if j0 is None or metrics_logger is None:
            return
        cfg = getattr(env_runner, "config", None)
        window = getattr(cfg, "metrics_num_episodes_for_smoothing", 100)
        window = max(1, math.ceil(window / max(1, getattr(cfg, "num_env_runners", 1) or 1)))
        for key, value in episode_swarm_metrics(barswarm_base(env, env_index), j0).items():
            metrics_logger.log_value(("swarm", key), value, reduce="mean", window=window)


_CALLBACK_CLASS = None


def swarm_callback_class():
    """``SwarmMetricsCallback``: ``_SwarmMetrics`` on RLlib's ``RLlibCallback``, built on first use.

    Built lazily so that this module imports without Ray (``--help`` and argument errors stay
    fast); it is reachable as ``training.rllib_train.SwarmMetricsCallback`` (module
    ``__getattr__``), which is how Ray's pickling finds it again in the env runners.
    """
    global _CALLBACK_CLASS
    if _CALLBACK_CLASS is None:
        try:
            from ray.rllib.callbacks.callbacks import RLlibCallback
        except ImportError:  # Ray 2.40
            from ray.rllib.algorithms.callbacks import DefaultCallbacks as RLlibCallback

        cls = type("SwarmMetricsCallback", (_SwarmMetrics, RLlibCallback), {"__doc__": _SwarmMetrics.__doc__})
        cls.__module__ = __name__
        _CALLBACK_CLASS = cls
    return _CALLBACK_CLASS


def __getattr__(name: str):
    if name == "SwarmMetricsCallback":
        return swarm_callback_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -------------------------------------------------------------------- algorithm
def hyperparameters(args: RLlibArgs) -> dict:
    """PPO settings as handed to ``PPOConfig.training`` (plus the model), recorded in config.json."""
    return {
        "train_batch_size_per_learner": args.train_batch_size,
        "minibatch_size": args.minibatch_size,
        "num_epochs": args.num_epochs,
        "lr": args.lr,
        "gamma": args.gamma,
        "lambda_": args.gae_lambda,
        "clip_param": args.clip_param,
        "entropy_coeff": args.entropy_coeff,
        "model": {"fcnet_hiddens": list(args.hiddens), "fcnet_activation": "tanh", "vf_share_layers": False},
    }


def segment_seed(args: RLlibArgs, saved: dict | None = None) -> int:
    """First env seed of a run segment (RLlib's ``config.seed``): ``train_seed_base(--seed)`` for a new run;
    for a resume (``saved``: the run's config.json), the seed after every training seed of the earlier segments.

    Episode e of sampling sub-env ``slot`` starts from ``segment_seed + slot + e * n_slots``
    (``training.seeds``, ``training.rllib_env``)."""
    if saved is None:
        return train_seed_base(args.seed)
    ranges = [r for r in saved.get("training_seeds", {}).get("rollouts", []) if r]
    return max([train_seed_base(args.seed) - 1, *(int(hi) for _, hi in ranges)]) + 1


def first_seeds(args: RLlibArgs, base: int) -> list[int]:
    """Seed range [first, last] of the first episode of every sampling sub-env (a segment's range when it starts)."""
    return [base, base + rllib_n_slots(args.num_env_runners, args.num_envs_per_env_runner) - 1]


def ppo_config(args: RLlibArgs, config, num_env_runners: int | None = None, seed: int | None = None):
    """The ``PPOConfig``: barswarm env, one shared RLModule, swarm-metric callback, seeds (``segment_seed``)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    hp = hyperparameters(args)
    model = hp.pop("model")
    runners = args.num_env_runners if num_env_runners is None else num_env_runners
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=config.to_dict())
        .env_runners(num_env_runners=runners, num_envs_per_env_runner=args.num_envs_per_env_runner)
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=shared_policy)
        .rl_module(model_config=DefaultModelConfig(**model))
        .training(**hp)
        .callbacks(swarm_callback_class())
        .reporting(metrics_num_episodes_for_smoothing=args.metrics_window)
        .debugging(seed=segment_seed(args) if seed is None else seed, log_level="ERROR")
    )


def build_algorithm(args: RLlibArgs, config, num_env_runners: int | None = None, seed: int | None = None):
    """Register the env and build the PPO algorithm (Ray must be initialised); ``seed``: ``segment_seed``."""
    import torch

    torch.set_num_threads(args.torch_threads)
    register()
    ppo = ppo_config(args, config, num_env_runners, seed)
    try:
        ppo.validate()
    except ValueError as exc:  # RLlib's own checks of the settings: one line
        raise RLlibTrainError(f"RLlib refuses the settings: {str(exc).splitlines()[0]}") from None
    return ppo.build_algo() if hasattr(ppo, "build_algo") else ppo.build()  # build_algo: Ray >= 2.42


def observation_record(config) -> dict:
    """What ``training.rllib_policy`` checks an env against: observation size, neighbour slots, own block."""
    from barswarm_env import barswarm_v0

    env = barswarm_v0.parallel_env(config=config)
    layout = env.unwrapped.obs_layout
    return {"size": int(layout.size), "n_slots": int(layout.n_slots), "own_size": int(layout.own_size)}


def run_config(args: RLlibArgs, config) -> dict:
    """The ``config.json`` of a new run (status ``training``)."""
    from barswarm_env import barswarm_v0

    base = segment_seed(args)
    action_size = int(barswarm_v0.parallel_env(config=config).action_space("bar_0").shape[0])
    return {
        "format": 1,
        "library": LIBRARY,
        "algo": "ppo",
        "policy_id": POLICY_ID,
        "env": config.to_dict(),
        "observation": observation_record(config),
        "action": {"size": action_size},
        "normalize_obs": False,
        "seed": args.seed,
        "pythonhashseed": os.environ.get("PYTHONHASHSEED"),  # None: this run does not repeat bit for bit
        "args": dataclasses.asdict(args),
        "hyperparameters": hyperparameters(args),
        "versions": package_versions("ray"),
        "command": " ".join(["barswarm-rllib", *sys.argv[1:]]) if sys.argv and sys.argv[0] else None,
        # one [first, last] range of env seeds per segment (training.seeds), updated at every checkpoint
        "training_seeds": {"rollouts": [first_seeds(args, base)], "demonstrations": None},
        "checkpoints": [],
        "segments": [],
        "status": "training",
    }


def _get(result: dict, *keys, default=math.nan):
    for k in keys:
        if not isinstance(result, dict) or k not in result:
            return default
        result = result[k]
    return result


def iteration_row(result: dict, seconds: float, n_bars: int) -> dict:
    """One ``metrics.csv`` row from an ``Algorithm.train()`` result."""
    runners = result.get("env_runners", {})
    env_steps = int(_get(runners, "num_env_steps_sampled", default=0))
    agent_steps = _get(runners, "num_agent_steps_sampled", default={})
    episode_return = float(_get(runners, "episode_return_mean"))
    row = {
        "iteration": int(result["training_iteration"]),
        "env_steps": env_steps,
        "env_steps_total": int(_get(result, "num_env_steps_sampled_lifetime", default=0)),
        "agent_steps": int(sum(agent_steps.values())) if isinstance(agent_steps, dict) else int(agent_steps),
        "seconds": round(seconds, 3),
        "env_steps_per_s": round(env_steps / max(seconds, 1e-9), 1),
        "episodes": int(_get(runners, "num_episodes", default=0)),
        "episode_return_mean": episode_return,
        "agent_return_mean": episode_return / n_bars,
    }
    for key in SWARM_METRICS:
        row[key] = float(_get(runners, "swarm", key))
    return row


def format_row(row: dict) -> str:
    return (
        f"iter {row['iteration']:3d}: {row['env_steps']} env steps in {row['seconds']:.1f} s "
        f"({row['env_steps_per_s']:.0f} env steps/s, {row['env_steps_total']} in all); "
        f"episode return {row['episode_return_mean']:.3g} ({row['agent_return_mean']:.3g} per bar); "
        f"J reduction {row['j_reduction']:.3f}, final diameter {row['final_diameter']:.2f} m, "
        f"collisions {row['collisions']:.2f}, polar order {row['final_polar_order']:.3f}"
    )


@dataclass
class RunResult:
    out: Path
    checkpoint: Path
    rows: list[dict]


@dataclass
class Plan:
    """A checked job: arguments, env config and, for --resume, the run's record and latest checkpoint."""

    args: RLlibArgs
    config: object
    saved: dict | None = None
    checkpoint: Path | None = None
    done_iterations: int = 0

    @property
    def first_iteration(self) -> int:
        return self.done_iterations + 1

    @property
    def seed(self) -> int:
        """First env seed of this segment (``segment_seed``)."""
        return segment_seed(self.args, self.saved)


def checkpoint_iteration(path: Path) -> int:
    """The iteration of a checkpoint directory ``iter_<K>``."""
    return int(path.name.split("_")[-1])


def prepare(args: RLlibArgs, given: set[str]) -> Plan:
    """Check the arguments and, for --resume, the run directory, without starting Ray; raises RLlibTrainError."""
    out = Path(args.out)
    try:
        if not args.resume:
            check_fresh(out, args.overwrite)
            return Plan(args, validate(args))
        saved = read_saved(out)
        if saved.get("library") != LIBRARY:
            raise ValueError(f"--resume: {out / CONFIG_NAME} is not an RLlib run (library {saved.get('library')!r})")
        args = resumed_args(args, given, saved, RESUME_OVERRIDES, out)
    except ValueError as exc:
        raise RLlibTrainError(str(exc)) from None
    latest = saved.get("latest_checkpoint")
    if not latest or not (out / latest).is_dir():
        raise RLlibTrainError(f"--resume: no checkpoint in {out / CHECKPOINT_DIR}")
    done = checkpoint_iteration(out / latest)
    if done >= args.iterations:
        raise RLlibTrainError(
            f"--resume: the latest checkpoint (iteration {done}) already reaches --iterations {args.iterations}; "
            "raise --iterations to continue"
        )
    return Plan(args, validate(args), saved, (out / latest).resolve(), done)


def record_seeds_used(algo, record: dict) -> None:
    """Extend the segment's seed range in ``record`` to the last env seed its episodes have started from."""
    from .rllib_env import last_seed_used

    last = last_seed_used(algo)
    current = record["training_seeds"]["rollouts"][-1]
    if last is not None and last > current[1]:
        current[1] = int(last)


def save_checkpoint(algo, out: Path, iteration: int, record: dict) -> Path:
    record_seeds_used(algo, record)
    path = (out / CHECKPOINT_DIR / f"iter_{iteration:06d}").resolve()
    algo.save_to_path(str(path))
    record["checkpoints"].append(str(path.relative_to(out.resolve())))
    record["latest_checkpoint"] = record["checkpoints"][-1]
    write_json(path / CONFIG_NAME, record)  # a checkpoint carries the env it was trained on
    return path


class StopRequest:
    """SIGINT handling during training: the first Ctrl-C stops after the running iteration, a second aborts.

    Stopping at an iteration boundary leaves a consistent checkpoint (the learner and the env
    runners are between updates); an iteration takes seconds.
    """

    def __init__(self):
        self.requested = False
        self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("barswarm-rllib: stopping after this iteration (Ctrl-C again to abort)", file=sys.stderr, flush=True)

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _metrics_file(out: Path, plan: Plan | None):
    """metrics.csv opened for this segment: new, or (resume) cut back to the restored checkpoint and appended to."""
    path = out / METRICS_NAME
    if plan is None or plan.saved is None:
        fh = path.open("w", newline="")
        csv.DictWriter(fh, fieldnames=METRICS_FIELDS).writeheader()
        return fh
    rows = []
    if path.exists():
        with path.open(newline="") as old:
            rows = [r for r in csv.DictReader(old) if int(r["iteration"]) <= plan.done_iterations]
    fh = path.open("w", newline="")
    writer = csv.DictWriter(fh, fieldnames=METRICS_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    return fh


def train(args: RLlibArgs, config, algo, plan: Plan | None = None) -> RunResult:
    """Run ``algo`` up to ``--iterations``: print and log each, checkpoint, write the run directory.

    With a resume ``plan``, ``algo`` is first restored from the run's latest checkpoint; the
    record, metrics and checkpoints continue. SIGINT stops after the running iteration with a
    checkpoint (``RLlibInterrupted``).
    """
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    resumed = plan is not None and plan.saved is not None
    if resumed:
        algo.restore_from_path(str(plan.checkpoint))
        record = plan.saved
        record["training_seeds"]["rollouts"].append(first_seeds(args, int(algo.config.seed)))
        record["status"] = "training"
    else:
        record = run_config(args, config)
    record.setdefault("segments", [])
    write_json(out / CONFIG_NAME, record)
    first = plan.first_iteration if resumed else 1
    rows, checkpoint, t_start = [], None, time.perf_counter()
    with _metrics_file(out, plan) as fh, StopRequest() as stop:
        writer = csv.DictWriter(fh, fieldnames=METRICS_FIELDS)
        for k in range(first, args.iterations + 1):
            t0 = time.perf_counter()
            result = algo.train()
            row = iteration_row(result, time.perf_counter() - t0, config.n_bars)
            rows.append(row)
            writer.writerow(row)
            fh.flush()
            print(format_row(row), flush=True)
            if k % args.checkpoint_freq == 0 or k == args.iterations or stop.requested:
                checkpoint = save_checkpoint(algo, out, row["iteration"], record)
            if stop.requested and k < args.iterations:
                break
    seconds = round(time.perf_counter() - t_start, 1)
    record_seeds_used(algo, record)
    record["segments"].append({"iterations": [first, rows[-1]["iteration"]], "seconds": seconds, "resumed": resumed})
    record.update(
        status="interrupted" if stop.requested and rows[-1]["iteration"] < args.iterations else "done",
        iterations=rows[-1]["iteration"],
        env_steps=rows[-1]["env_steps_total"],
        wall_time_s=round(sum(s["seconds"] for s in record["segments"]), 1),
    )
    write_json(out / CONFIG_NAME, record)
    write_json(checkpoint / CONFIG_NAME, record)
    if record["status"] == "interrupted":
        raise RLlibInterrupted(f"interrupted after iteration {rows[-1]['iteration']}; checkpoint {checkpoint}")
    return RunResult(out, checkpoint, rows)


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
        "command": " ".join(["barswarm-rllib", *sys.argv[1:]]) if sys.argv and sys.argv[0] else None,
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


# ---------------------------------------------------------------------- Ray
def probe_address(address: str, timeout: float = 5.0) -> None:
    """For ``HOST:PORT``, fail in one line unless something listens there (``ray.init`` would wait for minutes)."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", "local" or a ray:// client address: Ray resolves and reports those itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise RLlibTrainError(
            f"no Ray cluster at {address} ({exc.strerror or exc}): start one with 'ray start --head' "
            "or pass --address auto on a node of the cluster"
        ) from None


class RaySession:
    """``ray.init`` (local or ``address``) unless Ray is already initialised; shuts down only what it started."""

    def __init__(self, address: str | None, num_cpus: int | None):
        self.address, self.num_cpus, self.started = address, num_cpus, False

    def __enter__(self):
        import ray

        if ray.is_initialized():
            return self
        if self.address:
            probe_address(self.address)
        # workers of a cluster do not inherit the driver's environment: hand them its hash seed
        hashseed = os.environ.get("PYTHONHASHSEED")
        runtime_env = {"env_vars": {"PYTHONHASHSEED": hashseed}} if hashseed is not None else None
        try:
            if self.address:
                ray.init(address=self.address, runtime_env=runtime_env)
            else:
                ray.init(num_cpus=self.num_cpus or os.cpu_count(), include_dashboard=False, runtime_env=runtime_env)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {self.address!r}" if self.address else "a local Ray"
            raise RLlibTrainError(f"could not start or join {where}: {str(exc).splitlines()[0]}") from None
        self.started = True
        return self

    def __exit__(self, *exc):
        import ray

        if self.started:
            ray.shutdown()


def main(argv=None) -> int:
    args, given = parse_command(argv)
    try:
        counts = parse_runner_counts(args.benchmark_runners) if args.benchmark_runners else None
        plan = Plan(args, validate(args)) if counts is not None else prepare(args, given)
        args, config = plan.args, plan.config
        if importlib.util.find_spec("ray") is None:
            raise RLlibTrainError('Ray RLlib is not installed: pip install -e ".[rllib]"')
        with RaySession(args.address, args.num_cpus):
            if counts is not None:
                print(json.dumps(benchmark(args, config, counts), indent=2))
                return 0
            if args.overwrite and not args.resume:
                clear_run(Path(args.out), RUN_FILES)
            algo = build_algorithm(args, config, seed=plan.seed)
            try:
                result = train(args, config, algo, plan)
            finally:
                algo.stop()
    except RLlibTrainError as exc:
        print(f"barswarm-rllib: error: {exc}", file=sys.stderr)
        return 2
    except RLlibInterrupted as exc:
        print(f"barswarm-rllib: {exc}; continue with --resume", file=sys.stderr)
        return 130  # the shell's code for SIGINT
    except KeyboardInterrupt:  # the second Ctrl-C: no checkpoint of the running iteration
        print("barswarm-rllib: aborted; --resume continues from the latest checkpoint", file=sys.stderr)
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
