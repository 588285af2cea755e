"""The run record (``config.json``) and the checkpoints of an RLlib run directory.

``run_config`` is the record of a new run (the common part from ``training.core.run_plan``);
``save_checkpoint`` writes ``checkpoints/iter_<K>/`` with a copy of the record and extends the
segment's seed range to the last seed used; ``latest_checkpoint`` is what ``--resume``
continues from.
"""

from __future__ import annotations

from pathlib import Path

from ..core import run_plan
from ..core.run_dir import CONFIG_NAME, write_json
from ..core.versions import package_versions
from .algorithm import POLICY_ID, first_seeds, hyperparameters, segment_seed
from .args import RLlibArgs, RLlibTrainError, shield_options

CHECKPOINT_DIR = "checkpoints"

#: ``config.json["library"]`` of an RLlib run (``training.rllib.policy`` dispatches on it).
LIBRARY = "rllib"


def run_config(args: RLlibArgs, config, trainer: run_plan.Trainer) -> dict:
    """The ``config.json`` of a new run (status ``training``)."""
    return run_plan.new_record(
        trainer,
        args,
        config,
        algo="ppo",
        hyperparameters=hyperparameters(args),
        versions=package_versions("ray"),
        policy_id=POLICY_ID,
        shield=None if shield_options(args) is None else shield_options(args).record(),
        command=run_plan.command_line(trainer.prog),
        # one [first, last] range of env seeds per segment (training.core.seeds), updated at every checkpoint
        training_seeds={"rollouts": [first_seeds(args, segment_seed(args))], "demonstrations": None},
        checkpoints=[],
        segments=[],
        status="training",
    )


def checkpoint_iteration(path: Path) -> int:
    """The iteration of a checkpoint directory ``iter_<K>``."""
    return int(path.name.split("_")[-1])


def latest_checkpoint(out: Path, args: RLlibArgs, saved: dict) -> tuple[Path, int, list[str]]:
    """The checkpoint the record names last: (its directory, its iteration, no notes)."""
    latest = saved.get("latest_checkpoint")
    if not latest or not (out / latest).is_dir():
        raise RLlibTrainError(f"--resume: no checkpoint in {out / CHECKPOINT_DIR}")
    return (out / latest).resolve(), checkpoint_iteration(out / latest), []


def record_seeds_used(algo, record: dict) -> None:
    """Extend the segment's seed range in ``record`` to the last env seed its episodes have started from."""
    from .env import last_seed_used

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
