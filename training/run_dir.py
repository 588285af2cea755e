"""What training.train (SB3) and training.rllib_train share about a run directory ``--out``.

A run writes ``config.json`` (atomically, ``write_json``); a fresh run refuses an
``--out`` that holds one unless ``--overwrite`` (then ``clear_run`` deletes only what a
run writes); ``--resume`` takes every setting from the saved ``config.json`` except the
overrides the trainer allows (``resumed_args``). Errors are ``ValueError`` with a one-line
message; each trainer re-raises them as its own user error.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

CONFIG_NAME = "config.json"


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as JSON through a temporary file, so a reader never sees half a file."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    tmp.replace(path)


def check_fresh(out: Path, overwrite: bool) -> None:
    """A new run may not write into a run directory unless ``--overwrite``."""
    if (out / CONFIG_NAME).exists() and not overwrite:
        raise ValueError(f"{out} already holds a run: continue it with --resume, or start afresh with --overwrite")


def clear_run(out: Path, names) -> None:
    """Delete what a previous run wrote into ``out``: only ``names`` (files or directories)."""
    for name in names:
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def read_saved(out: Path) -> dict:
    """The ``config.json`` of the run to resume."""
    path = out / CONFIG_NAME
    if not path.is_file():
        raise ValueError(f"--resume: no {CONFIG_NAME} in {out}: nothing to resume")
    return json.loads(path.read_text())


def resumed_args(args, given: set[str], saved: dict, overrides, out: Path):
    """``args`` with every setting of the saved run except ``overrides``; refuses a changed setting."""
    saved_args = saved["args"]
    changed = sorted(k for k in given - set(overrides) if saved_args.get(k) != getattr(args, k))
    if changed:
        raise ValueError(
            f"--resume takes the run's settings from {out / CONFIG_NAME}; cannot change "
            + ", ".join("--" + k.replace("_", "-") for k in changed)
        )
    known = {f.name for f in dataclasses.fields(args)}
    return dataclasses.replace(args, **{k: v for k, v in saved_args.items() if k not in overrides and k in known})
