"""The run-directory logic both trainers share: checked plan, env config, run record, segments, resume.

``training.train`` (SB3) and ``training.rllib_train`` (RLlib) describe themselves once as a
``Trainer`` (program name, the ``config.json["library"]`` they write, the options ``--resume``
may change, the files a run writes, how to find the newest checkpoint); ``prepare`` then
checks the arguments and the run directory the same way for both, writing nothing:

* a fresh run: the arguments (``Trainer.validate``, which returns the env config), then
  ``--out`` (``training.core.run_dir.check_fresh``);
* ``--resume``: the saved ``config.json`` (``read_saved``; its ``format`` must be one this
  code reads, its ``library`` the trainer's), every setting taken from it except the allowed
  overrides (``resumed_args``), the arguments, then the newest usable checkpoint, which must
  lie below the requested budget (``--total-timesteps`` / ``--iterations``).

``new_record`` is the common part of a new run's ``config.json``; ``close_segment`` appends
one training segment and updates the totals. Errors are the trainer's own exception
(``Trainer.error``), printed by its ``main`` as one line, exit status 2.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .run_dir import CONFIG_NAME, check_fresh, read_saved, require_keys, resumed_args

#: ``config.json["format"]`` written by this code; resuming reads formats up to it.
RUN_FORMAT = 1


@dataclass(frozen=True)
class Trainer:
    """What differs between the trainers' run directories (see the module docstring)."""

    prog: str
    error: type[Exception]
    validate: Callable  # args -> env config; raises ``error``
    latest_checkpoint: Callable  # (out, args, saved) -> (path, done, notes on skipped ones); raises ``error``
    budget: str  # the field a resume must stay below: "total_timesteps" / "iterations"
    done_label: Callable[[int], str]  # 1200 -> "1200 timesteps", 2 -> "iteration 2"
    resume_overrides: tuple[str, ...]
    run_files: tuple[str, ...]
    saved_keys: tuple[str, ...] = ()
    library: str | None = None  # None: the SB3 runs, whose config.json has no "library"


@dataclass
class Plan:
    """A checked job: arguments, env config and, for --resume, the run's record and newest checkpoint."""

    args: object
    config: object
    saved: dict | None = None
    checkpoint: Path | None = None
    done: int = 0  # timesteps / iterations of that checkpoint

    @property
    def resumed(self) -> bool:
        return self.saved is not None


def env_kwargs(args, **extra) -> dict:
    """The env config of ``--scenario``, ``--n-bars``, ``extra`` (trainer settings) and ``--env KEY=VALUE`` (last)."""
    from barswarm_env.overrides import parse_env_overrides

    kwargs = {"scenario": args.scenario, **extra}
    if args.n_bars is not None:
        kwargs["n_bars"] = args.n_bars
    kwargs.update(parse_env_overrides(args.env))
    return kwargs


def env_config(args, error: type[Exception], **extra):
    """``make_config(**env_kwargs(args, **extra))``; a bad value is ``error`` with the config's own message."""
    from barswarm_env import make_config
    from barswarm_env.capacity import check_fits

    try:
        config = make_config(**env_kwargs(args, **extra))
        check_fits(config)  # the envs built from it must fit this machine (refused before anything is written)
        return config
    except (ValueError, TypeError) as exc:
        raise error(str(exc)) from None


def check_format(saved: dict, path: Path) -> None:
    fmt = saved.get("format", 1)
    if not isinstance(fmt, int) or isinstance(fmt, bool) or not 1 <= fmt <= RUN_FORMAT:
        raise ValueError(
            f"--resume: {path} has run format {fmt!r}; this version of barswarm reads formats 1..{RUN_FORMAT} "
            "(written by a newer barswarm? resume it with that version)"
        )


def prepare(trainer: Trainer, args, given: set[str]) -> Plan:
    """Check the arguments and the run directory, writing nothing; raises ``trainer.error``."""
    out = Path(args.out)
    if not args.resume:
        config = trainer.validate(args)
        try:
            check_fresh(out, args.overwrite)
        except ValueError as exc:
            raise trainer.error(str(exc)) from None
        return Plan(args, config)
    path = out / CONFIG_NAME
    try:
        saved = read_saved(out)
        check_format(saved, path)
        if saved.get("library") != trainer.library:
            what = f"an {trainer.library} run" if trainer.library else "a run of this trainer"
            raise ValueError(f"--resume: {path} is not {what} (library {saved.get('library')!r})")
        require_keys(saved, trainer.saved_keys, path, "--resume")
        args = resumed_args(args, given, saved, trainer.resume_overrides, out)
    except ValueError as exc:
        raise trainer.error(str(exc)) from None
    config = trainer.validate(args)
    checkpoint, done, skipped = trainer.latest_checkpoint(out, args, saved)
    for note in skipped:
        print(f"{trainer.prog}: skipping incomplete checkpoint {note}", file=sys.stderr)
    if skipped:
        print(f"{trainer.prog}: resuming from {checkpoint.name}, the newest complete one", file=sys.stderr)
    budget = getattr(args, trainer.budget)
    if done >= budget:
        flag = "--" + trainer.budget.replace("_", "-")
        raise trainer.error(
            f"--resume: the latest checkpoint ({trainer.done_label(done)}) already reaches {flag} {budget}; "
            f"raise {flag} to continue"
        )
    return Plan(args, config, saved, checkpoint, done)


def observation_record(config) -> dict:
    """What the loaders check an env against: observation size, neighbour slots, own-block size, scenario blocks.

    The size is the env's whole observation: the embodiment's layout plus the scenario's blocks
    (the orchard's trunks, goal and rows' direction), which the layout alone does not count;
    ``scenario_blocks`` names each of them with its width (``training.core.layout.scenario_blocks``).
    """
    from barswarm_env import barswarm_v0

    from .layout import scenario_blocks

    env = barswarm_v0.parallel_env(config=config)
    layout, space = env.unwrapped.obs_layout, env.observation_space(env.possible_agents[0])
    return {
        "size": int(space.shape[0]),
        "n_slots": int(layout.n_slots),
        "own_size": int(layout.own_size),
        "scenario_blocks": scenario_blocks(env),
    }


def action_size(config) -> int:
    from barswarm_env import barswarm_v0

    env = barswarm_v0.parallel_env(config=config)
    return int(env.action_space(env.possible_agents[0]).shape[0])


def command_line(prog: str) -> str | None:
    """The command that started this process, for the record (None when not run from a command line)."""
    return " ".join([prog, *sys.argv[1:]]) if sys.argv and sys.argv[0] else None


def new_record(trainer: Trainer, args, config, *, algo: str, hyperparameters: dict, versions: dict, **extra) -> dict:
    """The common part of a new run's ``config.json``; ``extra`` keys (seeds, checkpoints, ...) are added last."""
    record = {"format": RUN_FORMAT}
    if trainer.library:
        record["library"] = trainer.library
    record.update(
        algo=algo,
        env=config.to_dict(),
        observation=observation_record(config),
        action={"size": action_size(config)},
        normalize_obs=bool(getattr(args, "normalize", False)),
        seed=args.seed,
    )
    if trainer.library:
        record["pythonhashseed"] = os.environ.get("PYTHONHASHSEED")  # None: the run does not repeat bit for bit
    record.update(args=dataclasses.asdict(args), hyperparameters=hyperparameters, versions=versions)
    record.update(extra)
    record.setdefault("segments", [])
    return record


def close_segment(record: dict, segment: dict, status: str) -> dict:
    """Append a finished or interrupted ``segment`` (with its ``seconds``); set ``status`` and the total wall time."""
    if status != "done":
        segment = {**segment, "status": status}
    record.setdefault("segments", []).append(segment)
    record["wall_time_s"] = round(sum(s["seconds"] for s in record["segments"]), 1)
    record["status"] = status
    return record
