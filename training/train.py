"""Train one parameter-shared policy for every bar with Stable-Baselines3 (``python -m training.train``).

Every option is a field of ``TrainArgs`` below (one docstring per field; the
command line is generated from them, ``--help`` lists them). A run directory
``--out DIR`` receives:

* ``model.zip`` (SB3), ``vecnormalize.json`` and SB3's ``vecnormalize.pkl``
  (observation/reward statistics, when ``--normalize``; ``load_policy`` reads the JSON),
  ``config.json`` (env config, algorithm and hyperparameters, package versions, seeds,
  observation layout, ``status``, one ``segments`` entry per training segment and the
  total ``wall_time_s``; what ``training.load_policy`` and ``training.compare`` rebuild the
  env from);
* ``tb/`` TensorBoard logs (``tensorboard --logdir DIR``): SB3's losses and
  ``rollout/ep_rew_mean`` plus ``eval/*`` swarm metrics;
* ``checkpoints/model_<T>_steps.zip`` (+ VecNormalize statistics) every ``--checkpoint-freq``
  timesteps; ``--resume`` continues from the newest complete one (a truncated zip or one
  without its statistics is skipped, with a note on stderr);
* ``eval_history.csv``: swarm metrics of deterministic held-out episodes against timesteps;
* ``bc.json`` with ``--bc-warmstart``: the behaviour-cloning losses.

Timesteps are agent transitions: one env step of ``n_envs`` copies of ``N`` bars
is ``n_envs * N`` timesteps.

A fresh run starts only in a new or empty ``--out`` (``training.run_dir``); with
``--overwrite`` it deletes only the files named by ``RUN_FILES``. Every argument is
checked before anything is written; errors are one line on stderr, exit status 2.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .args_cli import dataclass_parser, parse_given
from .run_dir import CONFIG_NAME, check_fresh, clear_run, read_saved, require_keys, resumed_args, write_json
from .seeds import TRAIN_SEED_BLOCK, demo_seed_base, train_seed_base
from .versions import package_versions

ALGOS = ("ppo", "sac")
#: --policy choices (training.policy.POLICY_KINDS)
POLICIES = ("mlp", "set")

LOG_STD_BOUND = 20.0
"""``--log-std-init`` must lie in [-20, 20]: the initial std exp(+-20) stays a usable float32 scale."""


@dataclass
class TrainArgs:
    """Arguments of ``training.train`` (defaults: the documented recipe)."""

    algo: str = "ppo"
    """RL algorithm: ppo or sac"""
    total_timesteps: int = 15_000_000
    """agent transitions to train for in total (with --resume: including the checkpoint's)"""
    scenario: str = "paper_simulation"
    """env scenario preset (paper_simulation: the paper's 10 bars in a 6 m square)"""
    n_bars: int | None = None
    """override the scenario's number of bars"""
    collision_penalty: float = 10.0
    """training reward: the env's collision_penalty per new contact (env default 1.0; 10 trades a little J for
    fewer contacts, see the README); metrics do not depend on it"""
    action_cost: float = 0.01
    """training reward: minus this times ||action||^2 per agent and step (training.vec_env.ActionCost); makes
    resting still pay, which the potential reward alone does not"""
    env: list[str] = field(default_factory=list)
    """any env config field as KEY=VALUE (repeatable, applied last), e.g. --env max_cycles=300"""
    n_envs: int = 8
    """env copies batched in one VecEnv (each gives n_bars parameter-shared slots)"""
    n_workers: int = 0
    """native VecEnv: worker processes stepping copies beside the training process (0: none; 1 on 2 cores)"""
    seed: int = 0
    """seed of torch/numpy and of the training episodes (env seeds from (seed + 1) * 1e6)"""
    out: str = "runs/train"
    """run directory: model.zip, config.json, tb/, checkpoints/, eval_history.csv"""
    resume: bool = False
    """continue the run in --out from its latest checkpoint, up to --total-timesteps"""
    overwrite: bool = False
    """start afresh in an --out that already holds a run, deleting its model, checkpoints, logs and history"""
    vec_env: str = "native"
    """native (training.vec_env.BarSwarmVecEnv) or supersuit (PettingZoo tutorial route)"""
    normalize: bool = True
    """VecNormalize observations (statistics saved beside the model and applied at load time)"""
    norm_reward: bool = True
    """VecNormalize also scales rewards by the running std of the discounted return"""
    bc_warmstart: int = 0
    """expert episodes for a behaviour-cloning warm start before RL (0: learn from scratch)"""
    bc_epochs: int = 30
    """behaviour-cloning epochs over the demonstrations"""
    bc_noise: float = 0.2
    """std of the Gaussian noise on the executed expert action while collecting (labels stay clean)"""
    bc_value_epochs: int = 5
    """PPO only: epochs fitting the critic to the demonstrations' discounted returns"""
    learning_rate: float = 3e-4
    """Adam learning rate (RL)"""
    lr_schedule: str = "linear"
    """constant, or linear: decay the learning rate to 0 at --total-timesteps (steadier final policy)"""
    n_steps: int = 256
    """PPO: steps per slot per rollout (rollout size n_steps * n_envs * n_bars)"""
    batch_size: int = 4096
    """minibatch size"""
    n_epochs: int = 5
    """PPO: epochs over each rollout"""
    gamma: float = 0.99
    """discount factor (0.99: a horizon of about 100 steps = 5 s, the expert's aggregation time)"""
    gae_lambda: float = 0.95
    """PPO: GAE lambda"""
    clip_range: float = 0.2
    """PPO: clipping of the probability ratio"""
    ent_coef: float = 0.0
    """PPO: entropy bonus"""
    vf_coef: float = 0.5
    """PPO: value loss weight"""
    max_grad_norm: float = 0.5
    """PPO: gradient clipping"""
    target_kl: float | None = None
    """PPO: stop an update early when the KL to the old policy exceeds this"""
    log_std_init: float = -1.0
    """initial log std of the Gaussian policy (PPO) / of SAC's actor"""
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    """hidden layers of the policy and value networks, e.g. --net-arch 64 64"""
    buffer_size: int = 1_000_000
    """SAC: replay buffer size"""
    learning_starts: int = 10_000
    """SAC: transitions before learning starts"""
    train_freq: int = 1
    """SAC: env steps between updates"""
    gradient_steps: int = 4
    """SAC: gradient steps per update"""
    tau: float = 0.005
    """SAC: target network update rate"""
    eval_freq: int = 500_000
    """timesteps between evaluations (0: only at start and end)"""
    eval_episodes: int = 5
    """deterministic episodes per evaluation"""
    eval_seed: int = 100
    """first held-out seed of the evaluation callback"""
    checkpoint_freq: int = 1_000_000
    """timesteps between checkpoints"""
    progress_bar: bool = True
    """SB3's progress bar (tqdm + rich)"""
    torch_threads: int = 1
    """torch intra-op threads (1 leaves the other core to the env and to others)"""
    verbose: int = 0
    """SB3 verbosity (0, 1, 2)"""
    # --- set policy and varied sizes (training.set_policy, training.mixed_sizes) ---
    policy: str = "mlp"
    """mlp (SB3's MlpPolicy over the whole observation) or set (training.set_policy: one encoder per neighbour
    slot, mean and max pooled over present slots; runs on any slot count; observations are not normalised)"""
    set_embed: list[int] = field(default_factory=lambda: [64, 64])
    """--policy set: hidden layers of the per-slot encoder (the last is the embedding width)"""
    sizes: list[int] = field(default_factory=list)
    """train over several swarm sizes at once (training.mixed_sizes), e.g. --sizes 3 5 10 20: --n-envs copies
    of each, spawn and episode length scaled to the --n-bars env's density, all observing the largest N - 1
    neighbour slots; empty: only the --n-bars env"""


#: Options that --resume takes from the command line; the rest come from the run's config.json.
RESUME_OVERRIDES = (
    *("total_timesteps", "out", "resume", "overwrite", "progress_bar", "verbose", "torch_threads"),
    "n_workers",  # results do not depend on it
)

#: What a run writes into --out, as patterns of paths relative to it (only these are removed by --overwrite).
RUN_FILES = (
    *(r"model\.zip", r"vecnormalize\.pkl", r"eval_history\.csv", r"(config|bc|vecnormalize)\.json(\.tmp)?"),
    r"checkpoints/model_(vecnormalize_)?\d+_steps\.(zip|pkl|json(\.tmp)?)",
    r"tb/(ppo|sac)_\d+/events\.out\.tfevents\..+",
)


class TrainError(Exception):
    """A user error: printed as one line, exit status 2."""


# ------------------------------------------------------------------ command line
def build_parser():
    choices = {"algo": list(ALGOS), "policy": list(POLICIES)}
    return dataclass_parser(TrainArgs, "barswarm-train", __doc__.splitlines()[0], choices=choices)


def parse_args(argv=None) -> tuple[TrainArgs, set[str]]:
    """(arguments, names given on the command line)."""
    return parse_given(TrainArgs, build_parser(), argv)


def env_kwargs(args: TrainArgs) -> dict:
    from baselines.cli import parse_env_overrides

    kwargs = {"scenario": args.scenario, "collision_penalty": args.collision_penalty}
    if args.n_bars is not None:
        kwargs["n_bars"] = args.n_bars
    kwargs.update(parse_env_overrides(args.env))
    return kwargs


def validate(args: TrainArgs):
    """Check the arguments; return the env config. Raises ``TrainError``."""
    from barswarm_env import make_config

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
    if args.eval_seed + args.eval_episodes > TRAIN_SEED_BLOCK // 2:
        raise TrainError(f"--eval-seed must stay below {TRAIN_SEED_BLOCK // 2} (training seeds start above)")
    try:
        return make_config(**env_kwargs(args))
    except (ValueError, TypeError) as exc:
        raise TrainError(str(exc)) from None


def check_set_and_sizes(args: TrainArgs) -> None:
    """--policy, --set-embed and --sizes (set policy, varied sizes); raises ``TrainError``."""
    if args.policy not in POLICIES:
        raise TrainError(f"--policy {args.policy!r} is invalid: choose from {', '.join(POLICIES)}")
    if not args.set_embed or any(units < 1 for units in args.set_embed):
        raise TrainError(f"--set-embed {' '.join(map(str, args.set_embed))} is invalid: need >= 1 layer of >= 1 unit")
    if not args.sizes:
        return
    if any(n < 2 for n in args.sizes) or len(set(args.sizes)) != len(args.sizes):
        raise TrainError(f"--sizes {' '.join(map(str, args.sizes))} is invalid: distinct swarm sizes >= 2")
    if args.policy != "set":
        raise TrainError("--sizes needs --policy set (an MLP has one fixed number of neighbour slots)")
    if args.vec_env != "native" or args.n_workers:
        raise TrainError("--sizes needs --vec-env native and --n-workers 0")
    if args.resume:
        raise TrainError("--resume is not supported with --sizes (the varied-size seed streams are not resumed)")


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


# -------------------------------------------------------------------- run files
def observation_record(space, config, policy: str = "mlp") -> dict:
    """What ``load_policy`` checks an env against: observation size, neighbour slots, own-block size.

    For ``policy="set"`` also the slot size and slot fields (``training.set_policy.slot_record``).
    """
    from barswarm_env import barswarm_v0
    from barswarm_env.observations import NEIGHBOR

    layout = barswarm_v0.parallel_env(config=config).unwrapped.obs_layout
    n_slots = (int(space.shape[0]) - layout.own_size) // NEIGHBOR.size  # the VecEnv's (varied sizes: padded)
    record = {"size": int(space.shape[0]), "n_slots": n_slots, "own_size": int(layout.own_size)}
    if policy == "set":
        from .set_policy import slot_record

        record.update(slot_record())
    return record


def own_block_size(args: TrainArgs) -> int:
    from barswarm_env import barswarm_v0, make_config

    return int(barswarm_v0.parallel_env(config=make_config(**env_kwargs(args))).unwrapped.obs_layout.own_size)


def set_policy_records(args: TrainArgs) -> dict:
    """config.json entries of --policy: ``policy`` (what load_policy rebuilds) and, for set, the trained sizes."""
    if args.policy != "set":
        return {"policy": {"kind": "mlp"}}
    record = {"kind": "set", "own_size": own_block_size(args), "embed": list(args.set_embed)}
    return {"policy": record, "sizes": list(args.sizes)}


class LinearSchedule:
    """SB3 learning-rate schedule ``initial * progress_remaining`` (picklable, unlike a lambda)."""

    def __init__(self, initial: float):
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * progress_remaining

    def __repr__(self) -> str:
        return f"linear({self.initial})"


def algo_kwargs(args: TrainArgs, for_json: bool = False) -> dict:
    """The keyword arguments handed to the SB3 algorithm (``for_json``: as recorded in config.json)."""
    policy_kwargs = {"net_arch": list(args.net_arch), "log_std_init": args.log_std_init}
    if args.policy == "set":
        from .set_policy import set_policy_kwargs

        extra = set_policy_kwargs(own_block_size(args), args.set_embed)
        if for_json:
            extra["features_extractor_class"] = extra["features_extractor_class"].__name__
        policy_kwargs.update(extra)
    lr = args.learning_rate
    if args.lr_schedule == "linear":
        lr = repr(LinearSchedule(lr)) if for_json else LinearSchedule(lr)
    if args.algo == "ppo":
        return {
            "learning_rate": lr,
            "n_steps": args.n_steps,
            "batch_size": args.batch_size,
            "n_epochs": args.n_epochs,
            "gamma": args.gamma,
            "gae_lambda": args.gae_lambda,
            "clip_range": args.clip_range,
            "ent_coef": args.ent_coef,
            "vf_coef": args.vf_coef,
            "max_grad_norm": args.max_grad_norm,
            "target_kl": args.target_kl,
            "policy_kwargs": policy_kwargs,
        }
    return {
        "learning_rate": lr,
        "buffer_size": args.buffer_size,
        "learning_starts": args.learning_starts,
        "batch_size": args.batch_size,
        "tau": args.tau,
        "gamma": args.gamma,
        "train_freq": args.train_freq,
        "gradient_steps": args.gradient_steps,
        "policy_kwargs": policy_kwargs,
    }


class TrainInterrupted(Exception):
    """Training stopped by SIGINT after writing a checkpoint."""


def save_statistics(model, path_zip: Path, run_dir: Path) -> None:
    """The VecNormalize statistics that belong to ``path_zip``: SB3's pickle and the JSON ``load_policy`` reads."""
    from .policy import normalization_path
    from .sb3_files import save_normalizer

    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.save(str(normalization_path(path_zip, run_dir)))
        save_normalizer(normalizer, normalization_path(path_zip, run_dir, ".json"))


def save_interrupt_checkpoint(model, out: Path, normalize: bool) -> Path:
    """A checkpoint named like CheckpointCallback's, so that --resume finds it."""
    from .policy import CHECKPOINT_DIR

    directory = out / CHECKPOINT_DIR
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"model_{model.num_timesteps}_steps.zip"
    model.save(path)
    if normalize:
        save_statistics(model, path, out)
    return path


def checkpoint_problem(path: Path, out: Path, normalize: bool) -> str | None:
    """Why checkpoint ``path`` cannot be resumed (truncated zip, missing or damaged statistics), or None."""
    from .policy import normalization_path
    from .sb3_files import RunFileError, pickle_complete, read_normalizer, zip_complete

    reason = zip_complete(path)
    if reason or not normalize:
        return reason
    json_path, pkl_path = normalization_path(path, out, ".json"), normalization_path(path, out)
    if json_path.is_file():
        try:
            read_normalizer(json_path)
        except RunFileError as exc:
            return str(exc)
        return None
    if pkl_path.is_file():
        return pickle_complete(pkl_path)
    return f"its VecNormalize statistics ({json_path.name} or {pkl_path.name}) are missing"


def latest_checkpoint(out: Path, normalize: bool = False) -> tuple[Path, int, list[str]]:
    """The newest complete checkpoint: (zip, timesteps, notes on the newer ones it skipped)."""
    from .policy import CHECKPOINT_DIR, CHECKPOINT_RE

    found = []
    for p in (out / CHECKPOINT_DIR).glob("model_*_steps.zip"):
        match = CHECKPOINT_RE.match(p.name)
        if match:
            found.append((int(match.group(1)), p))
    if not found:
        raise TrainError(f"--resume: no checkpoint in {out / CHECKPOINT_DIR} (model_<T>_steps.zip)")
    skipped = []
    for steps, path in sorted(found, reverse=True):
        reason = checkpoint_problem(path, out, normalize)
        if reason is None:
            return path, steps, skipped
        skipped.append(f"{path.name} ({reason})")
    raise TrainError(f"--resume: no complete checkpoint in {out / CHECKPOINT_DIR}: " + "; ".join(skipped))


# ---------------------------------------------------------------------- training
def make_vec_env(args: TrainArgs, config, seed: int, first_episode: int = 0):
    from .vec_env import ActionCost, BarSwarmVecEnv, make_supersuit_vec_env

    if args.vec_env == "supersuit":
        venv = make_supersuit_vec_env(args.n_envs, seed=seed, config=config)
    elif args.sizes:
        from .mixed_sizes import MixedSizeVecEnv

        venv = MixedSizeVecEnv(config, args.sizes, n_envs=args.n_envs, seed=seed)
    else:
        venv = BarSwarmVecEnv(n_envs=args.n_envs, seed=seed, n_workers=args.n_workers, config=config)
        venv.seed(seed, first_episode=first_episode)
    return ActionCost(venv, args.action_cost) if args.action_cost > 0 else venv


def _rollout_seed_range(venv) -> list[int] | None:
    used = getattr(venv.unwrapped, "seeds_used", None)
    return list(used) if used else None


@dataclass
class Plan:
    """A checked training job: arguments, env config and, for --resume, the run's files."""

    args: TrainArgs
    config: object
    saved: dict | None = None
    checkpoint: Path | None = None
    checkpoint_steps: int = 0


#: What --resume needs from a run's config.json besides its "args".
SAVED_KEYS = ("algo", "env", "training_seeds.rollouts", "args.algo")


def prepare(args: TrainArgs, given: set[str]) -> Plan:
    """Check the arguments and the run directory, writing nothing; raises ``TrainError``."""
    out = Path(args.out)
    saved = None
    if args.resume:
        try:
            saved = read_saved(out)
            require_keys(saved, SAVED_KEYS, out / CONFIG_NAME, "--resume")
            args = resumed_args(args, given, saved, RESUME_OVERRIDES, out)
        except ValueError as exc:
            raise TrainError(str(exc)) from None
        config = validate(args)
        checkpoint, steps, skipped = latest_checkpoint(out, args.normalize)
        for note in skipped:
            print(f"barswarm-train: skipping incomplete checkpoint {note}", file=sys.stderr)
        if skipped:
            print(f"barswarm-train: resuming from {checkpoint.name}, the newest complete one", file=sys.stderr)
        if steps >= args.total_timesteps:
            raise TrainError(
                f"--resume: the latest checkpoint ({steps} timesteps) already reaches --total-timesteps "
                f"{args.total_timesteps}; raise --total-timesteps to continue"
            )
        return Plan(args, config, saved, checkpoint, steps)
    config = validate(args)
    try:
        check_fresh(out, args.overwrite)
    except ValueError as exc:
        raise TrainError(str(exc)) from None
    return Plan(args, config)


def load_checkpoint(algo_cls, args: TrainArgs, checkpoint: Path, venv, out: Path):
    """The model of ``checkpoint`` around ``venv``, its pickled entries rebuilt from ``args`` (none unpickled)."""
    from .sb3_files import RunFileError, load_model

    kwargs = algo_kwargs(args)
    replacements = {
        "policy_class": algo_cls.policy_aliases["MlpPolicy"],
        "observation_space": venv.observation_space,
        "action_space": venv.action_space,
        "learning_rate": kwargs["learning_rate"],
        "lr_schedule": kwargs["learning_rate"],  # replaced by SB3 from learning_rate
        "clip_range": args.clip_range,
        "train_freq": args.train_freq,
    }
    if args.policy == "set":
        replacements["policy_kwargs"] = kwargs["policy_kwargs"]
    try:
        return load_model(algo_cls, checkpoint, replacements, device="cpu", env=venv, tensorboard_log=str(out / "tb"))
    except RunFileError as exc:
        raise TrainError(f"--resume: {exc}") from None


def load_statistics(checkpoint: Path, out: Path, venv):
    """VecNormalize around ``venv`` with the checkpoint's statistics (the JSON; SB3's pickle for older runs)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from .policy import normalization_path
    from .sb3_files import RunFileError, load_vec_normalize

    json_path = normalization_path(checkpoint, out, ".json")
    try:
        if json_path.is_file():
            return load_vec_normalize(json_path, venv)
    except RunFileError as exc:
        raise TrainError(f"--resume: {exc}") from None
    norm_path = normalization_path(checkpoint, out)
    if not norm_path.is_file():
        raise TrainError(f"--resume: {json_path} is missing (the run normalises observations)")
    return VecNormalize.load(str(norm_path), venv)


def close_segment(run_config: dict, model, seconds: float, resumed: bool, venv, rollout_range, status: str) -> dict:
    """Record a finished or interrupted segment: its timesteps and seconds, the seeds used, the total wall time."""
    used = _rollout_seed_range(venv)
    if rollout_range is not None:
        if used is not None:
            run_config["training_seeds"]["rollouts"][-1] = used
        else:  # no episode ran (BC alone)
            run_config["training_seeds"]["rollouts"].pop()
    segment = {"timesteps": int(model.num_timesteps), "seconds": round(seconds, 1), "resumed": resumed}
    if status != "done":
        segment["status"] = status
    run_config.setdefault("segments", []).append(segment)
    run_config["timesteps"] = int(model.num_timesteps)
    run_config["wall_time_s"] = round(sum(s["seconds"] for s in run_config["segments"]), 1)
    run_config["status"] = status
    return run_config


def run(plan: Plan) -> Path:
    """Train (or resume) and write the run directory; returns it."""
    args, config, saved = plan.args, plan.config, plan.saved
    checkpoint, steps = plan.checkpoint, plan.checkpoint_steps
    out = Path(args.out)

    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from .callbacks import StatsCheckpointCallback, SwarmEvalCallback
    from .policy import MODEL_NAME

    torch.set_num_threads(args.torch_threads)
    algo_cls = {"ppo": PPO, "sac": SAC}[args.algo]
    out.mkdir(parents=True, exist_ok=True)
    n_slots_per_copy = config.n_bars
    kwargs = algo_kwargs(args)

    if saved is None:
        if args.overwrite:
            clear_run(out, RUN_FILES)
        venv = make_vec_env(args, config, train_seed_base(args.seed))
        if args.normalize:  # a set policy reads raw observations: per-column statistics would tell slots apart
            norm_obs = args.policy == "mlp"
            venv = VecNormalize(venv, norm_obs=norm_obs, norm_reward=args.norm_reward, gamma=args.gamma)
            if not norm_obs:  # unused statistics, so that the run files keep their one format
                from stable_baselines3.common.running_mean_std import RunningMeanStd

                venv.obs_rms = RunningMeanStd(shape=venv.observation_space.shape)
        # Seed torch/numpy here, not through the model's ``seed``: SB3 would also call venv.seed(seed),
        # which would move the training episodes onto small (held-out) env seeds.
        set_random_seed(args.seed)
        model = algo_cls("MlpPolicy", venv, device="cpu", tensorboard_log=str(out / "tb"), **kwargs)
        model.action_space.seed(args.seed)
        run_config = {
            "format": 1,
            "algo": args.algo,
            "env": config.to_dict(),
            "observation": observation_record(venv.observation_space, config, args.policy),
            "action": {"size": int(venv.action_space.shape[0])},
            "normalize_obs": bool(args.normalize) and args.policy == "mlp",
            **set_policy_records(args),
            "seed": args.seed,
            "args": dataclasses.asdict(args),
            "hyperparameters": algo_kwargs(args, for_json=True),
            "versions": package_versions("stable_baselines3"),
            "command": " ".join(["python -m training.train", *sys.argv[1:]]) if sys.argv[0] else None,
            "training_seeds": {"rollouts": [], "demonstrations": None},
            "eval_seeds": [args.eval_seed, args.eval_seed + args.eval_episodes - 1],
            "segments": [],
        }
        if args.bc_warmstart:
            from .imitation import collect_demonstrations, warm_start

            t0 = time.perf_counter()
            demos = collect_demonstrations(config, args.bc_warmstart, demo_seed_base(args.seed), args.bc_noise)
            run_config["training_seeds"]["demonstrations"] = [demos.seeds[0], demos.seeds[-1]]
            report = warm_start(
                model,
                demos,
                n_agents=config.n_bars,
                max_cycles=config.max_cycles,
                epochs=args.bc_epochs,
                value_epochs=args.bc_value_epochs if args.algo == "ppo" else 0,
                seed=args.seed,
            )
            bc = {**report.as_dict(), "episodes": args.bc_warmstart, "seconds": round(time.perf_counter() - t0, 1)}
            run_config["bc"] = bc
            write_json(out / "bc.json", bc)
            print(
                f"behaviour cloning on {args.bc_warmstart} expert episodes: validation MSE "
                f"{report.val_loss_before:.4f} -> {report.val_loss_after:.4f}"
            )
        reset_num_timesteps = True
        remaining = args.total_timesteps
    else:
        run_config = saved
        first_episode = steps // (args.n_envs * n_slots_per_copy * config.max_cycles) + 1
        venv = make_vec_env(args, config, train_seed_base(args.seed), first_episode=first_episode)
        if args.normalize:
            venv = load_statistics(checkpoint, out, venv)
        set_random_seed(args.seed + steps)
        model = load_checkpoint(algo_cls, args, checkpoint, venv, out)
        run_config.setdefault("segments", [])
        model.action_space.seed(args.seed + steps)
        reset_num_timesteps = False
        remaining = args.total_timesteps - model.num_timesteps
        print(f"resuming {out} from {checkpoint.name} ({model.num_timesteps} timesteps)")

    run_config["args"]["total_timesteps"] = args.total_timesteps
    rollout_range = None
    if hasattr(venv.unwrapped, "seeds_used"):
        # reserve the range this segment can use (replaced by the one actually used at the end)
        per_copy = math.ceil(remaining / (args.n_envs * n_slots_per_copy * config.max_cycles)) + 1
        base = venv.unwrapped.base_seed + venv.unwrapped.first_episode * args.n_envs
        rollout_range = [base, base + per_copy * args.n_envs - 1]
        run_config["training_seeds"]["rollouts"].append(rollout_range)
    write_json(out / CONFIG_NAME, {**run_config, "status": "training"})

    callbacks = CallbackList(
        [
            StatsCheckpointCallback(
                save_freq=max(1, args.checkpoint_freq // venv.num_envs),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
            ),
            SwarmEvalCallback(config, out, args.eval_freq, args.eval_episodes, args.eval_seed, verbose=1),
        ]
    )
    t0, start_steps = time.perf_counter(), model.num_timesteps
    if remaining > 0:
        try:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                progress_bar=args.progress_bar,
                tb_log_name=args.algo,
                reset_num_timesteps=reset_num_timesteps,
            )
        except KeyboardInterrupt:  # SIGINT / Ctrl-C: leave a checkpoint that --resume continues
            path = save_interrupt_checkpoint(model, out, args.normalize)
            seconds = time.perf_counter() - t0
            close_segment(run_config, model, seconds, saved is not None, venv, rollout_range, "interrupted")
            write_json(out / CONFIG_NAME, run_config)
            venv.close()
            raise TrainInterrupted(f"interrupted at {model.num_timesteps} timesteps; checkpoint {path}") from None
        except Exception as exc:  # a crash: say so in config.json rather than leave "training"
            write_json(out / CONFIG_NAME, {**run_config, "status": "failed", "error": f"{type(exc).__name__}: {exc}"})
            raise
    seconds = time.perf_counter() - t0
    model.save(out / MODEL_NAME)
    if args.normalize:
        save_statistics(model, out / MODEL_NAME, out)
    close_segment(run_config, model, seconds, saved is not None, venv, rollout_range, "done")
    write_json(out / CONFIG_NAME, run_config)
    venv.close()
    rate = (model.num_timesteps - start_steps) / max(seconds, 1e-9)
    print(
        f"trained {model.num_timesteps} timesteps in {seconds:.0f} s ({rate:.0f} timesteps/s); "
        f"wrote {out / MODEL_NAME}, {out / CONFIG_NAME}"
    )
    return out


def main(argv=None) -> int:
    try:
        plan = prepare(*parse_args(argv))
        run(plan)
    except TrainError as exc:
        print(f"barswarm-train: error: {exc}", file=sys.stderr)
        return 2
    except TrainInterrupted as exc:
        print(f"barswarm-train: {exc}; continue with --resume", file=sys.stderr)
        return 130  # the shell's code for SIGINT
    return 0


if __name__ == "__main__":
    sys.exit(main())
