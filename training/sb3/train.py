"""Train one parameter-shared policy for every bar with Stable-Baselines3 (``python -m training.train``).

Every option is a field of ``TrainArgs`` (``training.sb3.train_args``: one help text per
field; the command line is generated from them, ``--help`` lists them). A run directory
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
* ``dagger.json`` with ``--dagger-rounds``: the DAgger settings, per-round dataset sizes and losses.

``--bc-weight W_BC`` adds a behaviour-cloning term to PPO's loss (``training.sb3.bc_ppo.BCPPO``:
W_BC x the MSE to the expert's action on the rollout's observations; TensorBoard ``train/bc_loss``).

``--policy set`` trains the permutation-invariant set policy (``training.sb3.set_policy``; its
observations are not normalised, only its rewards) and ``--sizes`` trains it over several
swarm sizes at once (``training.sb3.mixed_sizes``); both are built in ``training.sb3.setup``.

Timesteps are agent transitions: one env step of ``n_envs`` copies of ``N`` bars
is ``n_envs * N`` timesteps.

A fresh run starts only in a new or empty ``--out`` (``training.core.run_dir``); with
``--overwrite`` it deletes only the files named by ``RUN_FILES``. Every argument is
checked before anything is written; errors are one line on stderr, exit status 2.
Planning, the resume checks and the run record are shared with the RLlib trainer
(``training.core.run_plan``); this module builds, trains and saves the SB3 model.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..core import run_plan
from ..core.run_dir import CONFIG_NAME, clear_run, write_json
from ..core.run_plan import Plan
from ..core.seeds import train_seed_base
from ..core.sigint import SigintRequest
from ..core.versions import package_versions
from .checkpoints import (
    latest_checkpoint,
    load_checkpoint,
    load_statistics,
    save_interrupt_checkpoint,
    save_statistics,
)
from .setup import (
    LinearSchedule,
    algo_kwargs,
    make_vec_env,
    observation_record,
    policy_class,
    rollout_seed_range,
    set_policy_records,
    shield_record,
)
from .train_args import (  # noqa: F401  (the command line's names, importable from here as before)
    ALGOS,
    LOG_STD_BOUND,
    PROG,
    RESUME_OVERRIDES,
    RUN_FILES,
    TrainArgs,
    TrainError,
    build_parser,
    check_hyperparameters,
    env_kwargs,
    parse_args,
    validate,
)
from .warm_start import check_teacher, dagger_rounds, demonstration_configs, warm_start_bc  # noqa: F401  (importable from here)

__all__ = ["LinearSchedule", "Plan", "TrainArgs", "TrainError", "TrainInterrupted", "main", "prepare", "run"]

#: What --resume needs from a run's config.json besides its "args".
SAVED_KEYS = ("algo", "env", "training_seeds.rollouts", "args.algo")


class TrainInterrupted(Exception):
    """Training stopped by SIGINT after writing a checkpoint; ``resumable``: whether ``--resume`` can continue it."""

    def __init__(self, message: str, resumable: bool = True):
        super().__init__(message)
        self.resumable = resumable


def interrupted(args: TrainArgs, message: str) -> TrainInterrupted:
    """The SIGINT report of a run: ``--resume`` is offered only where it is supported (not with ``--sizes``)."""
    return TrainInterrupted(message, resumable=not args.sizes)


def _newest_checkpoint(out: Path, args: TrainArgs, saved: dict):
    return latest_checkpoint(out, args.normalize)


def validate_run(args: TrainArgs):
    """``validate``, the teacher (``check_teacher``), then ``--init-from`` against the policy this run builds; the env
    config. ``TrainError``."""
    config = validate(args)
    check_teacher(args, config)
    if args.init_from:
        from .init_from import check_init_from

        try:
            obs_size = run_plan.observation_record(config)["size"]
            check_init_from(args.init_from, args.policy, set_policy_records(args)["policy"], args.net_arch, obs_size)
        except ValueError as exc:
            raise TrainError(str(exc)) from None
    return config


TRAINER = run_plan.Trainer(
    prog=PROG,
    error=TrainError,
    validate=validate_run,
    latest_checkpoint=_newest_checkpoint,
    budget="total_timesteps",
    done_label=lambda steps: f"{steps} timesteps",
    resume_overrides=RESUME_OVERRIDES,
    run_files=RUN_FILES,
    saved_keys=SAVED_KEYS,
)


def prepare(args: TrainArgs, given: set[str]) -> Plan:
    """Check the arguments and the run directory, writing nothing; raises ``TrainError``."""
    return run_plan.prepare(TRAINER, args, given)


@dataclass
class Segment:
    """The live pieces of one training segment (a fresh run, or one --resume)."""

    model: object
    venv: object
    record: dict
    remaining: int  # timesteps still to train
    resumed: bool
    rollout_range: list[int] | None = None


def _algo_class(args: TrainArgs):
    """SB3's PPO or SAC; with --bc-weight > 0, ``training.sb3.bc_ppo.BCPPO`` (PPO with the BC term)."""
    from stable_baselines3 import PPO, SAC

    if args.algo == "ppo" and args.bc_weight:
        from .bc_ppo import BCPPO

        return BCPPO
    return {"ppo": PPO, "sac": SAC}[args.algo]


def attach_bc(model, args: TrainArgs, config) -> None:
    """--bc-weight > 0: the expert that labels the rollouts (rebuilt from the config, never saved)."""
    if args.algo == "ppo" and args.bc_weight:
        from .bc_ppo import ExpertLabeller

        model.set_bc(args.bc_weight, ExpertLabeller(config))


def new_run_record(args: TrainArgs, config, observation_space) -> dict:
    """config.json of a new run; a set policy records the VecEnv's observation layout (``observation_space``)."""
    return run_plan.new_record(
        TRAINER,
        args,
        config,
        algo=args.algo,
        hyperparameters=algo_kwargs(args, for_json=True),
        versions=package_versions("stable_baselines3"),
        command=run_plan.command_line("python -m training.train"),
        training_seeds={"rollouts": [], "demonstrations": None},
        eval_seeds=[args.eval_seed, args.eval_seed + args.eval_episodes - 1],
        observation=observation_record(observation_space, config, args.policy),
        normalize_obs=bool(args.normalize) and args.policy == "mlp",
        shield=shield_record(args),
        **set_policy_records(args),
    )


def start_fresh(plan: Plan, out: Path) -> Segment:
    """A new model on a new VecEnv (after --overwrite has cleared the old run's files); BC warm start if asked."""
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    args, config = plan.args, plan.config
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
    kwargs = algo_kwargs(args)
    model = _algo_class(args)(policy_class(args), venv, device="cpu", tensorboard_log=str(out / "tb"), **kwargs)
    attach_bc(model, args, config)
    model.action_space.seed(args.seed)
    if args.init_from:
        from .init_from import load_init_weights

        load_init_weights(model, args.init_from)
    record = new_run_record(args, config, venv.observation_space)
    return Segment(model, venv, record, args.total_timesteps, resumed=False)


def warm_start_or_checkpoint(seg: Segment, args: TrainArgs, config, out: Path) -> None:
    """``warm_start_bc``, then ``--dagger-rounds``; SIGINT during them leaves the policy as far as it was cloned
    as a checkpoint (``TrainInterrupted``), and the record says ``interrupted``, as SIGINT during RL does."""
    t0 = time.perf_counter()
    try:
        groups = warm_start_bc(seg.model, args, config, seg.record, out)
        if args.dagger_rounds:
            dagger_rounds(seg.model, args, config, seg.record, out, groups)
    except KeyboardInterrupt:
        path = save_interrupt_checkpoint(seg.model, out, args.normalize)
        seg.record["bc"] = {"interrupted": True, "episodes": args.bc_warmstart}
        write_json(out / CONFIG_NAME, end_segment(seg, time.perf_counter() - t0, "interrupted"))
        seg.venv.close()
        raise interrupted(
            args, f"interrupted during the behaviour-cloning warm start, before any RL step; checkpoint {path} "
            "holds the policy as far as it was cloned"
        ) from None


def transitions_per_episode_round(args: TrainArgs, config) -> int:
    """Agent transitions while every env copy plays one episode."""
    return args.n_envs * config.n_bars * config.max_cycles


def start_resumed(plan: Plan, out: Path) -> Segment:
    """The checkpoint's model and statistics on a VecEnv that continues with episodes not played yet."""
    from stable_baselines3.common.utils import set_random_seed

    args, config, steps = plan.args, plan.config, plan.done
    first_episode = steps // transitions_per_episode_round(args, config) + 1
    venv = make_vec_env(args, config, train_seed_base(args.seed), first_episode=first_episode)
    if args.normalize:
        venv = load_statistics(plan.checkpoint, out, venv)
    set_random_seed(args.seed + steps)
    model = load_checkpoint(_algo_class(args), args, plan.checkpoint, venv, out)
    attach_bc(model, args, config)
    model.action_space.seed(args.seed + steps)
    plan.saved.setdefault("segments", [])
    print(f"resuming {out} from {plan.checkpoint.name} ({model.num_timesteps} timesteps)")
    return Segment(model, venv, plan.saved, args.total_timesteps - model.num_timesteps, resumed=True)


def reserve_rollout_seeds(seg: Segment, args: TrainArgs, config) -> None:
    """Record the env-seed range this segment may use (replaced by the one actually used at the end)."""
    inner = seg.venv.unwrapped
    if not hasattr(inner, "seeds_used"):
        return  # SuperSuit: its seeds are not tracked
    per_copy = math.ceil(seg.remaining / transitions_per_episode_round(args, config)) + 1
    base = inner.base_seed + inner.first_episode * args.n_envs
    seg.rollout_range = [base, base + per_copy * args.n_envs - 1]
    seg.record["training_seeds"]["rollouts"].append(seg.rollout_range)


def make_callbacks(args: TrainArgs, config, out: Path, venv, sigint: SigintRequest | None = None):
    """The run's callbacks; with ``sigint``, the first one stops the run at the step after a noted Ctrl-C."""
    from stable_baselines3.common.callbacks import CallbackList

    from .callbacks import StatsCheckpointCallback, StopOnSigint, SwarmEvalCallback

    checkpoints = StatsCheckpointCallback(
        save_freq=max(1, args.checkpoint_freq // venv.num_envs),
        save_path=str(out / "checkpoints"),
        name_prefix="model",
        save_vecnormalize=True,
    )
    callbacks = [checkpoints, SwarmEvalCallback(config, out, args.eval_freq, args.eval_episodes, args.eval_seed, 1)]
    if args.shield:
        from .callbacks import ShieldStatsCallback

        callbacks.append(ShieldStatsCallback())
    if sigint is not None:
        callbacks.insert(0, StopOnSigint(sigint))
    return CallbackList(callbacks)


def end_segment(seg: Segment, seconds: float, status: str) -> dict:
    """Record a finished or interrupted segment: its timesteps and seconds, the seeds used, the total wall time."""
    record, used = seg.record, rollout_seed_range(seg.venv)
    if seg.rollout_range is not None:
        if used is not None:
            record["training_seeds"]["rollouts"][-1] = used
        else:  # no episode ran (BC alone)
            record["training_seeds"]["rollouts"].pop()
    timesteps = int(seg.model.num_timesteps)
    run_plan.close_segment(
        record, {"timesteps": timesteps, "seconds": round(seconds, 1), "resumed": seg.resumed}, status
    )
    record["timesteps"] = timesteps
    return record


def learn(seg: Segment, args: TrainArgs, config, out: Path) -> float:
    """Train the remaining timesteps; SIGINT leaves a checkpoint (``TrainInterrupted``), a crash says "failed"."""
    t0 = time.perf_counter()
    if seg.remaining <= 0:
        return 0.0
    try:
        with SigintRequest() as sigint:  # Ctrl-C noted, raised at the next step (StopOnSigint): never lost
            seg.model.learn(
                total_timesteps=seg.remaining,
                callback=make_callbacks(args, config, out, seg.venv, sigint),
                progress_bar=args.progress_bar,
                tb_log_name=args.algo,
                reset_num_timesteps=not seg.resumed,
            )
    except KeyboardInterrupt:  # SIGINT / Ctrl-C: leave a checkpoint that --resume continues
        path = save_interrupt_checkpoint(seg.model, out, args.normalize)
        write_json(out / CONFIG_NAME, end_segment(seg, time.perf_counter() - t0, "interrupted"))
        seg.venv.close()
        raise interrupted(args, f"interrupted at {seg.model.num_timesteps} timesteps; checkpoint {path}") from None
    except Exception as exc:  # a crash: say so in config.json rather than leave "training"
        write_json(out / CONFIG_NAME, {**seg.record, "status": "failed", "error": f"{type(exc).__name__}: {exc}"})
        raise
    return time.perf_counter() - t0


def save_model(seg: Segment, args: TrainArgs, out: Path, seconds: float) -> None:
    from .policy import MODEL_NAME

    seg.model.save(out / MODEL_NAME)
    if args.normalize:
        save_statistics(seg.model, out / MODEL_NAME, out)
    write_json(out / CONFIG_NAME, end_segment(seg, seconds, "done"))
    seg.venv.close()


def run(plan: Plan) -> Path:
    """Train (or resume) and write the run directory; returns it."""
    import torch

    from .policy import MODEL_NAME

    args, config, out = plan.args, plan.config, Path(plan.args.out)
    torch.set_num_threads(args.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    seg = start_resumed(plan, out) if plan.resumed else start_fresh(plan, out)
    seg.record["args"]["total_timesteps"] = args.total_timesteps
    reserve_rollout_seeds(seg, args, config)
    write_json(out / CONFIG_NAME, {**seg.record, "status": "training"})  # before the warm start: SIGINT keeps a run
    if not plan.resumed and args.bc_warmstart:
        warm_start_or_checkpoint(seg, args, config, out)
    start_steps = seg.model.num_timesteps
    seconds = learn(seg, args, config, out)
    save_model(seg, args, out, seconds)
    rate = (seg.model.num_timesteps - start_steps) / max(seconds, 1e-9)
    print(
        f"trained {seg.model.num_timesteps} timesteps in {seconds:.0f} s ({rate:.0f} timesteps/s); "
        f"wrote {out / MODEL_NAME}, {out / CONFIG_NAME}"
    )
    return out


def main(argv=None) -> int:
    try:
        run(prepare(*parse_args(argv)))
    except TrainError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except TrainInterrupted as exc:
        then = "continue with --resume" if exc.resumable else "--resume is not supported with --sizes: start anew"
        print(f"{PROG}: {exc}; {then}", file=sys.stderr)
        return 130  # the shell's code for SIGINT
    return 0


if __name__ == "__main__":
    sys.exit(main())
