"""The imitation phase of a fresh training run: the BC warm start on expert demonstrations, then DAgger rounds.

``warm_start_bc`` writes ``bc.json``, ``dagger_rounds`` writes ``dagger.json``; both add
their reports and seed ranges to the run record. ``training.train`` calls them (SIGINT
during them is handled there, as during RL).
"""

from __future__ import annotations

import time
from pathlib import Path

from ..core.run_dir import write_json
from ..core.seeds import demo_seed_base
from .teacher import DEFAULT_TEACHER
from .train_args import TrainArgs, TrainError, barrier_loss, near_contact_weight, row_budget, teacher_spec


def warm_start_bc(model, args: TrainArgs, config, record: dict, out: Path) -> list:
    """Behaviour cloning on expert demonstrations before RL; its losses go to ``bc.json`` and the record.

    ``--teacher`` / ``--teacher-env`` (``training.sb3.teacher``) label them; the teacher goes to ``bc.json`` too.

    Returns the demonstrations (one ``DemoGroup`` per size): round 0 of ``--dagger-rounds``.

    With ``--sizes`` the expert plays ``--bc-warmstart`` episodes at every size, on each size
    group's own env (``training.sb3.mixed_sizes.sized_config``), padded to the common slot count.
    """
    from .imitation import collect_sized_demonstrations, warm_start_groups

    t0, c0 = time.perf_counter(), time.process_time()
    configs = demonstration_configs(args, config)
    teacher = teacher_spec(args)
    groups = collect_sized_demonstrations(
        configs,
        args.bc_warmstart,
        demo_seed_base(args.seed),
        args.bc_noise,
        row_budget(args),
        barrier_loss(args),
        teacher=teacher,
    )
    record["training_seeds"]["demonstrations"] = [groups[0].demos.seeds[0], groups[-1].demos.seeds[-1]]
    report = warm_start_groups(
        model,
        groups,
        epochs=args.bc_epochs,
        value_epochs=args.bc_value_epochs if args.algo == "ppo" else 0,
        seed=args.seed,
        near=near_contact_weight(args),
        barrier=barrier_loss(args),
    )
    sizes = [c.n_bars for c in configs]
    bc = {**report.as_dict(), "episodes": args.bc_warmstart, "sizes": sizes, "teacher": teacher.as_dict(),
          "seconds": round(time.perf_counter() - t0, 1),
          "cpu_seconds": round(time.process_time() - c0, 1)}  # fmt: skip
    record["bc"] = bc
    write_json(out / "bc.json", bc)
    print(
        f"behaviour cloning on {args.bc_warmstart} expert episodes per size {sizes}: validation MSE "
        f"{report.val_loss_before:.4f} -> {report.val_loss_after:.4f}"
    )
    return groups


def dagger_rounds(model, args: TrainArgs, config, record: dict, out: Path, groups: list) -> None:
    """``--dagger-rounds`` after the warm start (``training.sb3.dagger``); settings and per-round sizes and losses go to
    ``dagger.json`` and the record (``record["dagger"]``), the learner-rollout seeds to ``training_seeds``."""
    from .dagger import dagger_seed_base, run_dagger
    from .train_args import dagger_options

    t0, c0 = time.perf_counter(), time.process_time()
    report, _ = run_dagger(
        model,
        groups,
        demonstration_configs(args, config),
        dagger_options(args),
        dagger_seed_base(args.seed),
        row_budget(args),
        teacher_spec(args),
        epochs=args.bc_epochs,
        value_epochs=args.bc_value_epochs if args.algo == "ppo" else 0,
        seed=args.seed,
        near=near_contact_weight(args),
        barrier=barrier_loss(args),
    )
    dagger = {
        **report.as_dict(),
        "seconds": round(time.perf_counter() - t0, 1),
        "cpu_seconds": round(time.process_time() - c0, 1),
    }
    record["dagger"] = dagger
    record["training_seeds"]["dagger"] = report.seeds
    write_json(out / "dagger.json", dagger)
    for r in report.rounds:
        print(
            f"DAgger round {r['round']} (beta {r['beta']:.3g}): {r['new_samples']} new samples, "
            f"{r['total_samples']} in all; validation MSE {r['val_loss_before']:.4f} -> {r['val_loss_after']:.4f}"
        )


def demonstration_configs(args: TrainArgs, config) -> list:
    """The envs the expert demonstrates on: the training env, or with ``--sizes`` each size group's env."""
    if not args.sizes:
        return [config]
    from .mixed_sizes import sized_config

    n_slots = max(args.sizes) - 1  # MixedSizeVecEnv's common slot count
    return [sized_config(config, n, n_slots, args.size_reward) for n in args.sizes]


def check_teacher(args: TrainArgs, config) -> None:
    """--teacher names an observation-only policy, --teacher-env fields that leave what it observes alone, on every
    env the teacher labels (``Teacher.check``); both need the imitation phase (--bc-warmstart)."""
    teacher = teacher_spec(args)
    if teacher.is_default:
        return
    flag = "--teacher" if args.teacher != DEFAULT_TEACHER else "--teacher-env"
    if not args.bc_warmstart:
        raise TrainError(f"{flag} needs --bc-warmstart: the teacher labels the demonstrations and DAgger's states")
    if args.bc_weight:
        raise TrainError(f"{flag} is invalid with --bc-weight={args.bc_weight}: the PPO BC term labels with the expert")
    configs = demonstration_configs(args, config)
    try:
        teacher.check_name()
        for c in configs:
            teacher.teacher_config(c)
        teacher.check(configs[-1])
    except (TypeError, ValueError) as exc:
        message = str(exc).replace("teacher env ", "--teacher-env ", 1).replace("teacher=", "--teacher=", 1)
        raise TrainError(message) from None
