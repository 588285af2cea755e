"""The RLlib training loop: plan a run (shared with SB3, ``training.core.run_plan``), train, checkpoint, record.

``prepare`` checks the arguments and the run directory without starting Ray; ``train`` runs
an algorithm up to ``--iterations``, writing ``metrics.csv``, checkpoints and ``config.json``;
a resume restores the latest checkpoint first and continues the record, the metrics and the
seeds. SIGINT stops after the running iteration with a checkpoint (``RLlibInterrupted``).
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path

from ..core import run_plan
from ..core.run_dir import CONFIG_NAME, write_json
from ..core.run_plan import Plan
from .algorithm import first_seeds
from .args import PROG, RESUME_OVERRIDES, RUN_FILES, RLlibArgs, RLlibInterrupted, RLlibTrainError, validate
from .metrics import METRICS_FIELDS, format_row, iteration_row, metrics_file
from .record import LIBRARY, latest_checkpoint, record_seeds_used, run_config, save_checkpoint
from .session import StopRequest

TRAINER = run_plan.Trainer(
    prog=PROG,
    error=RLlibTrainError,
    validate=validate,
    latest_checkpoint=latest_checkpoint,
    budget="iterations",
    done_label=lambda k: f"iteration {k}",
    resume_overrides=RESUME_OVERRIDES,
    run_files=RUN_FILES,
    library=LIBRARY,
)


def prepare(args: RLlibArgs, given: set[str]) -> Plan:
    """Check the arguments and, for --resume, the run directory, without starting Ray; raises RLlibTrainError."""
    return run_plan.prepare(TRAINER, args, given)


@dataclass
class RunResult:
    out: Path
    checkpoint: Path
    rows: list[dict]


def start_record(args: RLlibArgs, config, algo, plan: Plan) -> dict:
    """Restore ``algo`` from the plan's checkpoint; the saved record with this segment's first seed range."""
    algo.restore_from_path(str(plan.checkpoint))
    record = plan.saved
    record["training_seeds"]["rollouts"].append(first_seeds(args, int(algo.config.seed)))
    record["status"] = "training"
    return record


def train(args: RLlibArgs, config, algo, plan: Plan | None = None) -> RunResult:
    """Run ``algo`` up to ``--iterations``: print and log each, checkpoint, write the run directory.

    With a resume ``plan``, ``algo`` is first restored from the run's latest checkpoint; the
    record, metrics and checkpoints continue. SIGINT stops after the running iteration with a
    checkpoint (``RLlibInterrupted``).
    """
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    resumed = plan is not None and plan.resumed
    record = start_record(args, config, algo, plan) if resumed else run_config(args, config, TRAINER)
    record.setdefault("segments", [])
    write_json(out / CONFIG_NAME, record)
    first = plan.done + 1 if resumed else 1
    rows, checkpoint, t_start = [], None, time.perf_counter()
    with metrics_file(out, plan.done if resumed else None) as fh, StopRequest() as stop:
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
    last = rows[-1]["iteration"]
    status = "interrupted" if stop.requested and last < args.iterations else "done"
    segment = {"iterations": [first, last], "seconds": seconds, "resumed": resumed}
    run_plan.close_segment(record, segment, status)
    record.update(iterations=last, env_steps=rows[-1]["env_steps_total"])
    write_json(out / CONFIG_NAME, record)
    write_json(checkpoint / CONFIG_NAME, record)
    if record["status"] == "interrupted":
        raise RLlibInterrupted(f"interrupted after iteration {rows[-1]['iteration']}; checkpoint {checkpoint}")
    return RunResult(out, checkpoint, rows)
