"""The arguments of ``training.rllib_train``: ``RLlibArgs``, its command line and its checks (no Ray import).

Every option is one field of ``RLlibArgs`` (``training.core.args_cli.arg``: default and help).
``validate`` checks every value before Ray starts and returns the env config; errors are
``RLlibTrainError`` (one line on stderr, exit status 2).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core import run_plan
from ..core.args_cli import arg, dataclass_parser, parse_given
from ..core.shield import ShieldTraining, penalty_arg, setting_arg, shield_training

PROG = "barswarm-rllib"
DESCRIPTION = "Scale-out training on Ray RLlib: one PPO policy shared by every bar"


@dataclass
class RLlibArgs:
    """Arguments of ``training.rllib_train`` (defaults: iterations of a few seconds on 2 CPU cores)."""

    iterations: int = arg(
        20, "training iterations (each: sample --train-batch-size env steps, then PPO epochs over them)"
    )
    num_env_runners: int = arg(1, "Ray actors that sample episodes in parallel (0: sample in the driver process)")
    num_envs_per_env_runner: int = arg(1, "env copies stepped together (vectorised) inside each env runner")
    address: str | None = arg(None, "Ray cluster to join, e.g. auto or HEAD_IP:6379 (default: start a local Ray)")
    num_cpus: int | None = arg(None, "CPUs of the local Ray (default: this machine's); ignored with --address")
    out: str = arg("runs/rllib", "run directory: config.json, checkpoints/, metrics.csv")
    scenario: str = arg(
        "paper_simulation", "env scenario preset (paper_simulation: the paper's 10 bars in a 6 m square)"
    )
    n_bars: int | None = arg(None, "override the scenario's number of bars")
    env: list[str] = arg(
        factory=list,
        help="any env config field as KEY=VALUE (repeatable), e.g. --env max_cycles=300",
        metavar="KEY=VALUE",
    )
    shield: bool = arg(
        False,
        "safety filter in the loop (baselines.safety.ShieldedEnv in every env runner): the physics runs the "
        "filtered action, the learner keeps its own",
    )
    shield_penalty: float | None = penalty_arg()
    shield_setting: list[str] = setting_arg()
    seed: int = arg(
        0,
        "seed of torch/numpy and of the training episodes (env seeds from (seed + 1) * 1e6, as in "
        "training.train); runs repeat bit for bit only with PYTHONHASHSEED set (RLlib orders agents through "
        "Python sets)",
    )
    train_batch_size: int = arg(1000, "env steps sampled per iteration (times N bars agent transitions)")
    minibatch_size: int = arg(1000, "agent transitions per PPO minibatch (RLlib requires <= --train-batch-size)")
    num_epochs: int = arg(5, "PPO epochs over each iteration's batch")
    lr: float = arg(3e-4, "Adam learning rate")
    gamma: float = arg(0.99, "discount factor")
    gae_lambda: float = arg(0.95, "GAE lambda")
    clip_param: float = arg(0.2, "PPO clipping of the probability ratio")
    entropy_coeff: float = arg(0.0, "entropy bonus")
    hiddens: list[int] = arg(
        [64, 64],
        "hidden layers of the policy and of the (separate) value network, e.g. --hiddens 64 64",
        metavar="UNITS",
    )
    checkpoint_freq: int = arg(10, "iterations between checkpoints (the last iteration is always checkpointed)")
    resume: bool = arg(
        False,
        "continue the run in --out from its latest checkpoint, up to --iterations (its other settings come "
        "from its config.json)",
    )
    overwrite: bool = arg(
        False,
        "start afresh in an --out that already holds a run, deleting its config.json, metrics.csv and checkpoints",
    )
    metrics_window: int = arg(
        20,
        "at most this many episodes are averaged into the episode return and swarm metrics (RLlib's smoothing)",
    )
    torch_threads: int = arg(
        1, "torch threads of the learner in the driver (1 leaves the other cores to the env runners)"
    )


#: Options that --resume takes from the command line; the rest come from the run's config.json.
RESUME_OVERRIDES = (
    *("iterations", "out", "resume", "overwrite", "address", "num_cpus", "torch_threads", "checkpoint_freq"),
)

#: What a run writes into --out, as patterns of paths relative to it (training.core.run_dir; only these are removed by
#: --overwrite). A checkpoint iter_<K>/ is RLlib's own directory tree, removed whole.
RUN_FILES = (r"config\.json(\.tmp)?", r"metrics\.csv", r"checkpoints/iter_\d+/")


class RLlibTrainError(Exception):
    """A user error: printed as one line, exit status 2."""


class RLlibInterrupted(Exception):
    """Training stopped by SIGINT at an iteration boundary, after writing a checkpoint."""


def build_parser():
    return dataclass_parser(RLlibArgs, PROG, DESCRIPTION)


def parse_command(argv=None) -> tuple[RLlibArgs, set[str]]:
    """(arguments, names given on the command line)."""
    return parse_given(RLlibArgs, build_parser(), argv)


def parse_args(argv=None) -> RLlibArgs:
    return parse_command(argv)[0]


def env_kwargs(args: RLlibArgs) -> dict:
    return run_plan.env_kwargs(args)


def shield_options(args: RLlibArgs) -> ShieldTraining | None:
    """--shield, --shield-penalty and --shield-setting as a ``ShieldTraining`` (None without --shield)."""
    try:
        return shield_training(args.shield, args.shield_penalty, args.shield_setting)
    except (TypeError, ValueError) as exc:
        raise RLlibTrainError(str(exc)) from None


def validate(args: RLlibArgs):
    """Check the arguments without starting Ray; return the env config. Raises ``RLlibTrainError``."""
    shield_options(args)
    for name in ("iterations", "num_envs_per_env_runner", "train_batch_size", "minibatch_size", "num_epochs"):
        if getattr(args, name) < 1:
            raise RLlibTrainError(f"--{name.replace('_', '-')}={getattr(args, name)} is invalid: must be >= 1")
    for name in ("checkpoint_freq", "metrics_window", "torch_threads"):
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
    return run_plan.env_config(args, RLlibTrainError)
