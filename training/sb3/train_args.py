"""The arguments of ``training.train`` (SB3): ``TrainArgs``, its command line and its checks.

Every option is one field of ``TrainArgs`` (``training.core.args_cli.arg``: default and help);
the command line is generated from the fields. ``validate`` checks every value before anything
is written and returns the env config; errors are ``TrainError`` (one line, exit status 2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..core import run_plan
from ..core.args_cli import arg, dataclass_parser, parse_given
from ..core.seeds import TRAIN_SEED_BLOCK
from ..core.shield import ShieldTraining, penalty_arg, penalty_kind_arg, setting_arg, shield_training
from .barrier_loss import BarrierLoss, action_is_twist
from .dagger import DaggerOptions, check_seed_span
from .near_contact import NearContactWeight
from .policy import POLICY_KINDS
from .teacher import DEFAULT_TEACHER, Teacher

PROG = "barswarm-train"
DESCRIPTION = "Train one parameter-shared policy for every bar with Stable-Baselines3 (python -m training.train)."

ALGOS = ("ppo", "sac")
#: --policy choices: the kinds ``load_policy`` rebuilds (``training.sb3.policy.POLICY_KINDS``).
POLICIES = POLICY_KINDS

LOG_STD_BOUND = 20.0
"""``--log-std-init`` must lie in [-20, 20]: the initial std exp(+-20) stays a usable float32 scale."""


@dataclass
class TrainArgs:
    """Arguments of ``training.train`` (defaults: the documented recipe)."""

    algo: str = arg("ppo", "RL algorithm: ppo or sac")
    total_timesteps: int = arg(
        15_000_000, "agent transitions to train for in total (with --resume: including the checkpoint's)"
    )
    scenario: str = arg(
        "paper_simulation", "env scenario preset (paper_simulation: the paper's 10 bars in a 6 m square)"
    )
    n_bars: int | None = arg(None, "override the scenario's number of bars")
    collision_penalty: float = arg(
        10.0,
        "training reward: the env's collision_penalty per new contact (env default 1.0; 10 trades a little J "
        "for fewer contacts, see the README); metrics do not depend on it",
    )
    action_cost: float = arg(
        0.01,
        "training reward: minus this times ||action||^2 per agent and step (training.sb3.vec_env.ActionCost); "
        "makes resting still pay, which the potential reward alone does not",
    )
    env: list[str] = arg(
        factory=list,
        help="any env config field as KEY=VALUE (repeatable, applied last), e.g. --env max_cycles=300",
        metavar="KEY=VALUE",
    )
    shield: bool = arg(
        False,
        "safety filter in the loop (baselines.safety, training.core.shield): the physics runs the filtered action, "
        "the learner keeps its own; needs --vec-env native, without --sizes",
    )
    shield_penalty: float | None = penalty_arg()
    shield_penalty_kind: str | None = penalty_kind_arg()
    shield_setting: list[str] = setting_arg()
    n_envs: int = arg(8, "env copies batched in one VecEnv (each gives n_bars parameter-shared slots)")
    n_workers: int = arg(
        0, "native VecEnv: worker processes stepping copies beside the training process (0: none; 1 on 2 cores)"
    )
    seed: int = arg(0, "seed of torch/numpy and of the training episodes (env seeds from (seed + 1) * 1e6)")
    out: str = arg("runs/train", "run directory: model.zip, config.json, tb/, checkpoints/, eval_history.csv")
    resume: bool = arg(False, "continue the run in --out from its latest checkpoint, up to --total-timesteps")
    overwrite: bool = arg(
        False,
        "start afresh in an --out that already holds a run, deleting its model, checkpoints, logs and history",
    )
    vec_env: str = arg(
        "native", "native (training.sb3.vec_env.BarSwarmVecEnv) or supersuit (PettingZoo tutorial route)"
    )
    normalize: bool = arg(
        True, "VecNormalize observations (statistics saved beside the model and applied at load time)"
    )
    norm_reward: bool = arg(True, "VecNormalize also scales rewards by the running std of the discounted return")
    bc_warmstart: int = arg(
        0, "expert episodes (with --sizes: per size) for a behaviour-cloning warm start before RL (0: from scratch)"
    )
    bc_epochs: int = arg(30, "behaviour-cloning epochs over the demonstrations")
    bc_noise: float = arg(
        0.2, "std of the Gaussian noise on the executed expert action while collecting (labels stay clean)"
    )
    bc_value_epochs: int = arg(5, "PPO only: epochs fitting the critic to the demonstrations' discounted returns")
    bc_max_rows: int = arg(
        0,
        "at most this many (step, agent) rows kept of every expert and DAgger episode, drawn uniformly "
        "(training.sb3.imitation.Demonstrations.thin); 0: all. Needs --bc-value-epochs 0 with PPO (whole episodes)",
    )
    bc_size_rows: list[str] = arg(
        factory=list,
        help="per-size row budget (repeatable, with --sizes; instead of --bc-max-rows): every expert and DAgger "
        "episode of N bars (and of its crowded copy) keeps at most ROWS of its (step, agent) rows, drawn as by "
        "--bc-max-rows; sizes not named keep every row. Needs --bc-value-epochs 0 with PPO (whole episodes)",
        metavar="N=ROWS",
    )
    bc_near_weight: float = arg(
        NearContactWeight.weight,
        "loss weight of the expert and DAgger rows whose smallest clearance to an observed neighbour is below "
        "--bc-near-clearance (training.sb3.near_contact); 1: every row alike",
    )
    bc_near_clearance: float = arg(
        NearContactWeight.clearance, "clearance [m] below which a row is near contact (--bc-near-weight)"
    )
    bc_barrier_weight: float = arg(
        BarrierLoss.weight,
        "weight of the barrier-condition loss of the warm start and DAgger fits (training.sb3.barrier_loss): a hinge "
        "on the safety filter's conditions at the expert's label, rigid bars only; 0: off",
    )
    bc_barrier_margin: float = arg(
        BarrierLoss.margin, "extra margin [m] on every barrier condition of --bc-barrier-weight (0: the filter's own)"
    )
    bc_barrier_relative: bool = arg(
        BarrierLoss.relative,
        "--bc-barrier-weight: lower each condition to the expert's label where the label breaks it (ask the policy "
        "to be no less safe than the expert, not safer)",
    )
    bc_barrier_sizes: list[int] = arg(
        factory=list,
        help="--bc-barrier-weight only on the rows of these swarm sizes (each one of --sizes; their crowded DAgger "
        "copies too), e.g. --bc-barrier-sizes 30 50; empty: every size",
        metavar="N",
    )
    # --- DAgger after the warm start (training.sb3.dagger; defaults: training.sb3.dagger.DaggerOptions) ---
    dagger_rounds: int = arg(
        DaggerOptions.rounds,
        "DAgger rounds after --bc-warmstart (training.sb3.dagger): roll the learner out, label its states with the "
        "expert, behaviour-clone on all rounds' data (--bc-epochs); 0: none",
    )
    dagger_episodes: int = arg(
        DaggerOptions.episodes, "DAgger: learner episodes per round on every training env and on its crowded copy"
    )
    dagger_beta: float = arg(
        DaggerOptions.beta, "DAgger: round k executes the expert's action with probability beta^k per bar and step"
    )
    dagger_crowd: float = arg(
        DaggerOptions.crowd, "DAgger: spawn_size factor of the crowded copy of every training env (1: none)"
    )
    # --- the teacher of the demonstrations and DAgger's labels (training.sb3.teacher) ---
    teacher: str = arg(
        DEFAULT_TEACHER,
        "policy that labels the expert demonstrations and DAgger's states (a registered name, baselines.policies; "
        "e.g. expert+shield: the expert wearing the safety filter); default: the scenario's expert",
        metavar="NAME",
    )
    teacher_env: list[str] = arg(
        factory=list,
        help="env config field as KEY=VALUE (repeatable) that only --teacher's law reads, e.g. --teacher-env "
        "repulsion=0.06; only fields that leave the observation layout, the actions and the agents alone; the "
        "training env and its metrics keep their own config",
        metavar="KEY=VALUE",
    )
    init_from: str | None = arg(
        None,
        "start RL from the policy weights of this SB3 run (training.sb3.init_from; same --policy and architecture), "
        "e.g. training/pretrained_set",
        metavar="RUN",
    )
    bc_weight: float = arg(
        0.0,
        "PPO: W_BC of a behaviour-cloning term in the loss, W_BC x the MSE between the policy's mean action and the "
        "expert's on the rollout's observations, labelled on the fly (training.sb3.bc_ppo); needs the env's own "
        "observations (--policy set, or --no-normalize); 0: plain PPO",
    )
    learning_rate: float = arg(3e-4, "Adam learning rate (RL)")
    lr_schedule: str = arg(
        "linear",
        "constant, or linear: decay the learning rate to 0 at --total-timesteps (steadier final policy)",
    )
    n_steps: int = arg(256, "PPO: steps per slot per rollout (rollout size n_steps * n_envs * n_bars)")
    batch_size: int = arg(4096, "minibatch size")
    n_epochs: int = arg(5, "PPO: epochs over each rollout")
    gamma: float = arg(
        0.99, "discount factor (0.99: a horizon of about 100 steps = 5 s, the expert's aggregation time)"
    )
    gae_lambda: float = arg(0.95, "PPO: GAE lambda")
    clip_range: float = arg(0.2, "PPO: clipping of the probability ratio")
    ent_coef: float = arg(0.0, "PPO: entropy bonus")
    vf_coef: float = arg(0.5, "PPO: value loss weight")
    max_grad_norm: float = arg(0.5, "PPO: gradient clipping")
    target_kl: float | None = arg(None, "PPO: stop an update early when the KL to the old policy exceeds this")
    log_std_init: float = arg(-1.0, "initial log std of the Gaussian policy (PPO) / of SAC's actor")
    net_arch: list[int] = arg(
        [64, 64], "hidden layers of the policy and value networks, e.g. --net-arch 64 64", metavar="UNITS"
    )
    buffer_size: int = arg(1_000_000, "SAC: replay buffer size")
    learning_starts: int = arg(10_000, "SAC: transitions before learning starts")
    train_freq: int = arg(1, "SAC: env steps between updates")
    gradient_steps: int = arg(4, "SAC: gradient steps per update")
    tau: float = arg(0.005, "SAC: target network update rate")
    eval_freq: int = arg(500_000, "timesteps between evaluations (0: only at start and end)")
    eval_episodes: int = arg(5, "deterministic episodes per evaluation")
    eval_seed: int = arg(100, "first held-out seed of the evaluation callback")
    checkpoint_freq: int = arg(1_000_000, "timesteps between checkpoints")
    progress_bar: bool = arg(True, "SB3's progress bar (tqdm + rich)")
    torch_threads: int = arg(1, "torch intra-op threads (1 leaves the other core to the env and to others)")
    verbose: int = arg(0, "SB3 verbosity (0, 1, 2)")
    # --- set policy and varied sizes (training.sb3.set_policy, training.sb3.mixed_sizes) ---
    policy: str = arg(
        "mlp",
        "mlp (SB3's MlpPolicy over the whole observation) or set (training.sb3.set_policy: one encoder per neighbour "
        "slot, pooled over present slots (--set-pool); runs on any slot count; observations are not normalised)",
    )
    set_embed: list[int] = arg(
        [64, 64],
        "--policy set: hidden layers of the per-slot encoder (the last is the embedding width)",
        metavar="UNITS",
    )
    set_pool: list[str] = arg(
        ["mean", "max"],
        "--policy set: a pool over the present slots' embeddings (training.sb3.set_policy.POOLINGS: mean, max, "
        "sum); repeat for several: --set-pool mean --set-pool sum",
        metavar="POOL",
    )
    set_pair: list[str] = arg(
        factory=list,
        help="--policy set: a pair feature added to each slot's encoder input "
        "(training.sb3.pair_features.PAIR_FEATURES: clearance, inverse_clearance, bounded_inverse_clearance); "
        "repeat for several; none: the slot's fields only",
        metavar="FEATURE",
    )
    set_gate: bool = arg(
        False,
        "--policy set, PPO, bars: gate the action mean by a learned min over the present slots of sigmoid(psi(slot's "
        "clearance, its bounded inverse, the closing speed of the proposed action, closing speed / clearance)) "
        "(training.sb3.gate)",
    )
    set_near_slots: int | None = arg(
        None,
        "--policy set: the encoder (and --set-gate's gate) reads the nearest K slots; the slots beyond enter as one "
        "pool of their summed relative positions, orientation sines and count (training.sb3.set_policy); "
        "default: every slot through the encoder",
        metavar="K",
    )
    sizes: list[int] = arg(
        factory=list,
        help="train over several swarm sizes at once (training.sb3.mixed_sizes), e.g. --sizes 3 5 10 20: --n-envs "
        "copies of each, spawn and episode length scaled to the --n-bars env's density, all observing the largest "
        "N - 1 neighbour slots; empty: only the --n-bars env",
        metavar="N",
    )
    size_reward: str = arg(
        "same",
        "--sizes: each size's reward_scale (training.sb3.mixed_sizes.SIZE_REWARDS): same (the --n-bars env's for all) "
        "or pairs (times n(n-1)/(N(N-1)), n = --n-bars: potential rewards on one scale for every size)",
    )


#: Options that --resume takes from the command line; the rest come from the run's config.json.
RESUME_OVERRIDES = (
    *("total_timesteps", "out", "resume", "overwrite", "progress_bar", "verbose", "torch_threads"),
    "n_workers",  # results do not depend on it
)

#: What a run writes into --out, as patterns of paths relative to it (only these are removed by --overwrite).
RUN_FILES = (
    *(r"model\.zip", r"vecnormalize\.pkl", r"eval_history\.csv", r"(config|bc|dagger|vecnormalize)\.json(\.tmp)?"),
    r"checkpoints/model_(vecnormalize_)?\d+_steps\.(zip|pkl|json(\.tmp)?)",
    r"tb/(ppo|sac)_\d+/events\.out\.tfevents\..+",
)


class TrainError(Exception):
    """A user error: printed as one line, exit status 2."""


# ------------------------------------------------------------------ command line
def build_parser():
    return dataclass_parser(TrainArgs, PROG, DESCRIPTION, choices={"algo": list(ALGOS), "policy": list(POLICIES)})


def parse_args(argv=None) -> tuple[TrainArgs, set[str]]:
    """(arguments, names given on the command line)."""
    return parse_given(TrainArgs, build_parser(), argv)


def env_kwargs(args: TrainArgs) -> dict:
    return run_plan.env_kwargs(args, collision_penalty=args.collision_penalty)


def validate(args: TrainArgs):
    """Check the arguments; return the env config. Raises ``TrainError``."""
    if args.algo not in ALGOS:
        raise TrainError(f"--algo {args.algo!r} is invalid: choose from {', '.join(ALGOS)}")
    if args.lr_schedule not in ("constant", "linear"):
        raise TrainError(f"--lr-schedule {args.lr_schedule!r} is invalid: choose constant or linear")
    if args.vec_env not in ("native", "supersuit"):
        raise TrainError(f"--vec-env {args.vec_env!r} is invalid: choose native or supersuit")
    check_set_and_sizes(args)
    if args.total_timesteps < 0 or (args.total_timesteps == 0 and not args.bc_warmstart):
        raise TrainError(
            f"--total-timesteps={args.total_timesteps} is invalid: must be >= 1 (0 only with --bc-warmstart: BC alone)"
        )
    for name in ("n_envs", "n_steps", "batch_size", "n_epochs", "eval_episodes"):
        if getattr(args, name) < 1:
            raise TrainError(f"--{name.replace('_', '-')}={getattr(args, name)} is invalid: must be >= 1")
    if not 0 <= args.n_workers < args.n_envs:
        raise TrainError(f"--n-workers={args.n_workers} is invalid: must be from 0 to --n-envs - 1 = {args.n_envs - 1}")
    if args.n_workers and args.vec_env != "native":
        raise TrainError(f"--n-workers={args.n_workers} needs --vec-env native (SuperSuit has its own num_cpus)")
    for name in ("bc_warmstart", "eval_freq", "seed", "eval_seed", "action_cost", "learning_starts", "verbose"):
        if getattr(args, name) < 0:
            raise TrainError(f"--{name.replace('_', '-')}={getattr(args, name)} is invalid: must be >= 0")
    check_hyperparameters(args)
    if args.checkpoint_freq < 1:
        raise TrainError(f"--checkpoint-freq={args.checkpoint_freq} is invalid: must be >= 1")
    if not 0 < args.gamma <= 1:
        raise TrainError(f"--gamma={args.gamma} is invalid: must be in (0, 1]")
    if args.bc_warmstart == 1:
        raise TrainError("--bc-warmstart=1 is invalid: need >= 2 episodes (one is held out for validation)")
    check_dagger(args)
    check_shield(args)
    check_bc_weight(args)
    if args.eval_seed + args.eval_episodes > TRAIN_SEED_BLOCK // 2:
        raise TrainError(f"--eval-seed must stay below {TRAIN_SEED_BLOCK // 2} (training seeds start above)")
    config = run_plan.env_config(args, TrainError, collision_penalty=args.collision_penalty)
    check_set_env(args, config)
    check_barrier_loss(args, config)
    return config


def teacher_spec(args: TrainArgs) -> Teacher:
    """The ``Teacher`` of ``--teacher`` and ``--teacher-env`` (parsed, not checked: ``warm_start.check_teacher``)."""
    from barswarm_env.overrides import parse_env_overrides

    try:
        overrides = parse_env_overrides(args.teacher_env)
    except ValueError as exc:
        raise TrainError(str(exc).replace("--env", "--teacher-env", 1)) from None
    return Teacher(args.teacher, tuple(overrides.items()))


def check_set_env(args: TrainArgs, config) -> None:
    """--policy set and --sizes against the env: scenario blocks, every size group buildable; ``TrainError``.

    The set extractor reads a scenario's blocks after the neighbour slots (the orchard's trunks,
    goal, ...) at the end of the observation (``training.sb3.trunk_block``), so such an env is
    refused with ``--sizes``, whose smaller groups are padded by appending absent slots at the
    end, and with a crowded DAgger copy when the scenario keeps its own spawn region (the
    orchard: ``--dagger-crowd 1``). With ``--sizes`` every group observes ``max(sizes) - 1``
    slots, so an ``--env observed_neighbors`` is refused rather than replaced; each group's
    config is built here (the capacity check included), before anything is written.
    """
    if args.policy != "set":
        return
    if args.set_gate:
        from .gate import check_gate_embodiment

        try:
            check_gate_embodiment(config)
        except ValueError as exc:
            raise TrainError(f"--set-gate: {exc}") from None
    from barswarm_env import barswarm_v0
    from barswarm_env.scenarios.registry import scenario_class

    from ..core.layout import scenario_blocks

    blocks = scenario_blocks(barswarm_v0.parallel_env(config=config))
    if blocks and args.sizes:
        raise TrainError(
            f"--sizes is invalid with --policy set and scenario {config.scenario!r}: its observation block(s) "
            f"{blocks} follow the neighbour slots, which the sizes' padding would shift; train at one size there"
        )
    if args.dagger_rounds and args.dagger_crowd != 1 and not scenario_class(config.scenario).uses_spawn_size:
        raise TrainError(
            f"--dagger-crowd={args.dagger_crowd} is invalid with scenario {config.scenario!r}: it keeps its own spawn "
            "region (no spawn_size to shrink); use --dagger-crowd 1"
        )
    if not args.sizes:
        return
    from barswarm_env.overrides import parse_env_overrides

    if "observed_neighbors" in parse_env_overrides(args.env):
        raise TrainError(
            f"--env observed_neighbors=... and --sizes are exclusive: every size group observes max(sizes) - 1 = "
            f"{max(args.sizes) - 1} neighbour slots (padded), the set policy's common slot count"
        )
    from barswarm_env.capacity import check_fits

    from .mixed_sizes import sized_config

    for n in args.sizes:
        try:
            check_fits(sized_config(config, n, max(args.sizes) - 1, args.size_reward))  # before anything is written
        except (ValueError, TypeError) as exc:
            raise TrainError(f"--sizes {' '.join(map(str, args.sizes))}: size {n}: {exc}") from None


def check_set_and_sizes(args: TrainArgs) -> None:
    """--policy, --set-embed and --sizes (set policy, varied sizes); raises ``TrainError``."""
    if args.policy not in POLICIES:
        raise TrainError(f"--policy {args.policy!r} is invalid: choose from {', '.join(POLICIES)}")
    if not args.set_embed or any(units < 1 for units in args.set_embed):
        raise TrainError(f"--set-embed {' '.join(map(str, args.set_embed))} is invalid: need >= 1 layer of >= 1 unit")
    from .mixed_sizes import SIZE_REWARDS
    from .set_policy import check_pooling

    try:
        check_pooling(args.set_pool)
    except ValueError as exc:
        raise TrainError(f"--set-pool {' '.join(args.set_pool)} is invalid: {exc}") from None

    from .pair_features import check_pair_features

    try:
        check_pair_features(args.set_pair)
    except ValueError as exc:
        raise TrainError(f"--set-pair {' '.join(args.set_pair)} is invalid: {exc}") from None
    if args.set_pair and args.policy != "set":
        raise TrainError(f"--set-pair {' '.join(args.set_pair)} needs --policy set (pair features of its slot encoder)")

    if args.set_near_slots is not None and args.policy != "set":
        raise TrainError(f"--set-near-slots {args.set_near_slots} needs --policy set, not --policy {args.policy}")
    if args.set_near_slots is not None and args.set_near_slots < 1:
        raise TrainError(f"--set-near-slots {args.set_near_slots} is invalid: must be >= 1 (slots the encoder reads)")

    if args.set_gate and (args.policy != "set" or args.algo != "ppo"):
        raise TrainError(
            f"--set-gate needs --policy set and --algo ppo (it gates the Gaussian mean of the set policy), not "
            f"--policy {args.policy} --algo {args.algo}"
        )

    if args.size_reward not in SIZE_REWARDS:
        raise TrainError(f"--size-reward {args.size_reward!r} is invalid: choose from {', '.join(SIZE_REWARDS)}")
    if not args.sizes:
        if args.size_reward != "same":
            raise TrainError(f"--size-reward {args.size_reward} needs --sizes (one size has one reward scale)")
        return
    if any(n < 2 for n in args.sizes) or len(set(args.sizes)) != len(args.sizes):
        raise TrainError(f"--sizes {' '.join(map(str, args.sizes))} is invalid: distinct swarm sizes >= 2")
    if args.policy != "set":
        raise TrainError("--sizes needs --policy set (an MLP has one fixed number of neighbour slots)")
    if args.vec_env != "native" or args.n_workers:
        raise TrainError("--sizes needs --vec-env native and --n-workers 0")
    if args.resume:
        raise TrainError("--resume is not supported with --sizes (the varied-size seed streams are not resumed)")


def shield_options(args: TrainArgs) -> ShieldTraining | None:
    """--shield, --shield-penalty and --shield-setting as a ``ShieldTraining`` (None without --shield)."""
    try:
        return shield_training(args.shield, args.shield_penalty, args.shield_setting, args.shield_penalty_kind)
    except (TypeError, ValueError) as exc:
        raise TrainError(str(exc)) from None


def check_shield(args: TrainArgs) -> None:
    """The --shield options; the filter runs inside the native VecEnv's copies (not SuperSuit's, not --sizes)."""
    if shield_options(args) is None:
        return
    if args.vec_env != "native":
        raise TrainError(f"--shield needs --vec-env native (the filter runs in its copies), not {args.vec_env!r}")
    if args.sizes:
        raise TrainError(f"--shield is not supported with --sizes {' '.join(map(str, args.sizes))}: train one size")


def check_bc_weight(args: TrainArgs) -> None:
    """--bc-weight: >= 0, PPO only, on the env's own observations (the expert labels them on the fly)."""
    if args.bc_weight < 0:
        raise TrainError(f"--bc-weight={args.bc_weight} is invalid: must be >= 0 (0: plain PPO)")
    if not args.bc_weight:
        return
    if args.algo != "ppo":
        raise TrainError(f"--bc-weight={args.bc_weight} needs --algo ppo (a term of PPO's loss), not {args.algo!r}")
    if args.normalize and args.policy == "mlp":
        raise TrainError(
            f"--bc-weight={args.bc_weight} needs the env's own observations: --policy set, or --no-normalize "
            "(the expert cannot label VecNormalize's normalised observations)"
        )
    if args.sizes:
        raise TrainError(
            f"--bc-weight={args.bc_weight} is not supported with --sizes {' '.join(map(str, args.sizes))}: "
            "its expert labels one size's observations; train one size"
        )


def dagger_options(args: TrainArgs) -> DaggerOptions:
    return DaggerOptions(args.dagger_rounds, args.dagger_episodes, args.dagger_beta, args.dagger_crowd)


def near_contact_weight(args: TrainArgs) -> NearContactWeight:
    return NearContactWeight(args.bc_near_weight, args.bc_near_clearance)


def barrier_loss(args: TrainArgs) -> BarrierLoss:
    return BarrierLoss(
        args.bc_barrier_weight,
        args.bc_barrier_margin,
        relative=args.bc_barrier_relative,
        sizes=tuple(args.bc_barrier_sizes),
    )


def check_barrier_loss(args: TrainArgs, config) -> None:
    """The --bc-barrier-* options (``BarrierLoss.check``): they need the warm start and the rigid bars."""
    loss = barrier_loss(args)
    try:
        loss.check()
    except (TypeError, ValueError) as exc:
        raise TrainError(f"--bc-barrier-{exc}") from None
    if loss.margin and not loss.active:
        raise TrainError(f"--bc-barrier-margin={loss.margin} needs --bc-barrier-weight > 0")
    if loss.relative and not loss.active:
        raise TrainError("--bc-barrier-relative needs --bc-barrier-weight > 0")
    if loss.sizes and not loss.active:
        raise TrainError(f"--bc-barrier-sizes {' '.join(map(str, loss.sizes))} needs --bc-barrier-weight > 0")
    for n in loss.sizes:
        if n not in (args.sizes or []):
            sizes = " ".join(map(str, args.sizes)) if args.sizes else "(none given: it needs --sizes)"
            raise TrainError(f"--bc-barrier-sizes: N={n} is invalid: it is not one of --sizes {sizes}")
    if not loss.active:
        return
    if not args.bc_warmstart:
        raise TrainError(f"--bc-barrier-weight={loss.weight} needs --bc-warmstart (it adds to the imitation loss)")
    if not action_is_twist(config.embodiment):
        raise TrainError(
            f"--bc-barrier-weight={loss.weight} is invalid with embodiment={config.embodiment!r}: it needs the rigid "
            "bars (embodiment=bar), whose action is the safety filter's twist"
        )


def row_budget(args: TrainArgs):
    """The rows kept of every expert and DAgger episode (``training.sb3.imitation.episode_rows``): ``--bc-max-rows``
    (an int, 0: all), or with ``--bc-size-rows N=ROWS ...`` the mapping {N: ROWS}; raises ``TrainError``."""
    if not args.bc_size_rows:
        return args.bc_max_rows
    budget = {}
    for entry in args.bc_size_rows:
        size, _, rows = str(entry).partition("=")
        try:
            n, k = int(size), int(rows)
        except ValueError:
            n = k = None
        if n is None or k < 1:
            raise TrainError(f"--bc-size-rows={entry!r} is invalid: must be N=ROWS, N one of --sizes, ROWS an int >= 1")
        if n not in (args.sizes or []):
            sizes = " ".join(map(str, args.sizes)) if args.sizes else "(none given: it needs --sizes)"
            raise TrainError(f"--bc-size-rows={entry!r} is invalid: N={n} is not one of --sizes {sizes}")
        if n in budget:
            raise TrainError(f"--bc-size-rows={entry!r} is invalid: N={n} is given twice")
        budget[n] = k
    if args.bc_max_rows:
        raise TrainError(
            f"--bc-size-rows={args.bc_size_rows[0]!r} is invalid with --bc-max-rows={args.bc_max_rows}: use one of them"
        )
    if args.algo == "ppo" and args.bc_value_epochs:
        raise TrainError(
            f"--bc-size-rows={args.bc_size_rows[0]!r} needs --bc-value-epochs 0: "
            "the critic's returns need whole episodes"
        )
    return budget


def check_dagger(args: TrainArgs) -> None:
    """The --dagger-* options (``DaggerOptions.check``); DAgger needs the warm start's demonstrations."""
    options = dagger_options(args)
    try:
        options.check()
        check_seed_span(options, max(len(args.sizes), 1))
    except (TypeError, ValueError) as exc:
        raise TrainError(f"--dagger-{exc}") from None
    if isinstance(args.bc_max_rows, bool) or not isinstance(args.bc_max_rows, int) or args.bc_max_rows < 0:
        raise TrainError(f"--bc-max-rows={args.bc_max_rows!r} is invalid: must be an int >= 0 (0: every row)")
    if args.bc_max_rows and args.algo == "ppo" and args.bc_value_epochs:
        raise TrainError(
            f"--bc-max-rows={args.bc_max_rows} needs --bc-value-epochs 0: the critic's returns need whole episodes"
        )
    row_budget(args)  # --bc-size-rows
    try:
        near_contact_weight(args).check()
    except (TypeError, ValueError) as exc:
        raise TrainError(f"--bc-near-{exc}") from None
    if near_contact_weight(args).active and not args.bc_warmstart:
        raise TrainError(f"--bc-near-weight={args.bc_near_weight} needs --bc-warmstart (it weights imitation rows)")
    if options.rounds and not args.bc_warmstart:
        raise TrainError(f"--dagger-rounds={options.rounds} needs --bc-warmstart >= 2 (round 0: the expert's episodes)")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_hyperparameters(args: TrainArgs) -> None:
    """Refuse values that would crash or poison training (NaN weights) before anything is written."""
    for f in dataclasses.fields(args):  # also guards values taken from a config.json on --resume
        value = getattr(args, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise TrainError(f"{_flag(f.name)}={value} is invalid: must be a finite number")
    for name in ("learning_rate", "clip_range", "max_grad_norm"):
        if getattr(args, name) <= 0:
            raise TrainError(f"{_flag(name)}={getattr(args, name)} is invalid: must be > 0")
    for name in ("ent_coef", "vf_coef", "bc_noise", "bc_value_epochs"):
        if getattr(args, name) < 0:
            raise TrainError(f"{_flag(name)}={getattr(args, name)} is invalid: must be >= 0")
    for name in ("bc_epochs", "buffer_size", "train_freq", "torch_threads"):
        if getattr(args, name) < 1:
            raise TrainError(f"{_flag(name)}={getattr(args, name)} is invalid: must be >= 1")
    if not (args.gradient_steps >= 1 or args.gradient_steps == -1):
        raise TrainError(f"--gradient-steps={args.gradient_steps} is invalid: must be >= 1, or -1 (one per env step)")
    if args.target_kl is not None and args.target_kl <= 0:
        raise TrainError(f"--target-kl={args.target_kl} is invalid: must be > 0")
    if not 0 <= args.gae_lambda <= 1:
        raise TrainError(f"--gae-lambda={args.gae_lambda} is invalid: must be in [0, 1]")
    if not 0 < args.tau <= 1:
        raise TrainError(f"--tau={args.tau} is invalid: must be in (0, 1]")
    if abs(args.log_std_init) > LOG_STD_BOUND:
        bound = LOG_STD_BOUND
        raise TrainError(f"--log-std-init={args.log_std_init} is invalid: must be in [-{bound}, {bound}]")
    if any(units < 1 for units in args.net_arch):
        raise TrainError(f"--net-arch {' '.join(map(str, args.net_arch))} is invalid: every layer needs >= 1 unit")
