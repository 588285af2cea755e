"""What training.train (SB3) and training.rllib_train share about a run directory ``--out``.

A run writes ``config.json`` (atomically, ``write_json``). A fresh run (``check_fresh``)
starts only in an ``--out`` that does not exist or is empty; it refuses a file, an
unwritable path, a folder that holds a run (continue it with ``--resume``) and any other
non-empty folder, unless ``--overwrite``. With ``--overwrite`` ``clear_run`` deletes only
the files a run writes, named by each trainer's ``RUN_FILES`` patterns (regular
expressions of paths relative to ``--out``; one ending in ``/`` is a directory tree
the trainer writes whole, such as an RLlib checkpoint); everything else stays.
``--resume`` takes every setting from the saved ``config.json`` except the overrides the
trainer allows (``resumed_args``). Errors are ``ValueError`` with a one-line message;
each trainer re-raises them as its own user error.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from baselines.evaluation.out_dirs import check_writable_dir, matching_files, remove_matching

from .args_cli import field_types, type_name, value_fits

CONFIG_NAME = "config.json"


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as JSON through a temporary file, so a reader never sees half a file."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    tmp.replace(path)


def read_json_object(path: Path, what: str) -> dict:
    """A JSON object from ``path``; a missing, unreadable or damaged file is a one-line ``ValueError``."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{what}: {path} is missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what}: cannot read {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what}: {path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{what}: {path} is not a JSON object")
    return data


def require_keys(data: dict, keys, path: Path, what: str) -> None:
    """Refuse a config that lacks any of ``keys`` (``"a.b"`` looks inside ``data["a"]``)."""
    for key in keys:
        node = data
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ValueError(f"{what}: {path} is incomplete: it has no {key!r}")
            node = node[part]


def holds_run(out: Path) -> bool:
    return (Path(out) / CONFIG_NAME).exists()


def check_fresh(out: Path, overwrite: bool) -> None:
    """A new run writes only into a new or empty ``--out`` unless ``--overwrite`` (see the module docstring).

    Writes nothing: checks for a file, writability, a run, and other files in that order.
    """
    out = Path(out)
    check_writable_dir(out)
    if overwrite or not out.is_dir():
        return
    if holds_run(out):
        raise ValueError(f"{out} already holds a run: continue it with --resume, or start afresh with --overwrite")
    others = sorted(p.name for p in out.iterdir())
    if others:
        shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
        raise ValueError(
            f"--out {out} is not empty and holds no run ({shown}): choose a new or empty directory, or --overwrite "
            "to delete only the files a run writes there"
        )


def run_files(out: Path, patterns) -> list[Path]:
    """What ``clear_run`` would delete."""
    return matching_files(out, patterns) if Path(out).is_dir() else []


def clear_run(out: Path, patterns) -> list[Path]:
    """Delete what a previous run wrote into ``out``: only paths matching ``patterns``; returns them."""
    if not Path(out).is_dir():
        return []
    return remove_matching(out, patterns)


def read_saved(out: Path) -> dict:
    """The ``config.json`` of the run to resume (a damaged or incomplete one is a one-line ``ValueError``)."""
    path = Path(out) / CONFIG_NAME
    if not path.is_file():
        raise ValueError(f"--resume: no {CONFIG_NAME} in {out}: nothing to resume")
    saved = read_json_object(path, "--resume")
    require_keys(saved, ("args",), path, "--resume")
    if not isinstance(saved["args"], dict):
        raise ValueError(f"--resume: {path} is incomplete: its 'args' is not an object")
    return saved


def resumed_args(args, given: set[str], saved: dict, overrides, out: Path):
    """``args`` with every setting of the saved run except ``overrides``; refuses a changed setting."""
    saved_args = saved["args"]
    changed = sorted(k for k in given - set(overrides) if saved_args.get(k) != getattr(args, k))
    if changed:
        raise ValueError(
            f"--resume takes the run's settings from {out / CONFIG_NAME}; cannot change "
            + ", ".join("--" + k.replace("_", "-") for k in changed)
        )
    kinds = field_types(type(args))
    taken = {k: v for k, v in saved_args.items() if k not in overrides and k in kinds}
    for key, value in taken.items():
        if not value_fits(kinds[key], value):
            kind = type_name(kinds[key])
            raise ValueError(f"--resume: {out / CONFIG_NAME} is invalid: args.{key} = {value!r} is not of type {kind}")
    return dataclasses.replace(args, **taken)
