"""The output folder of a script (``--out``): writable, new or empty, and ``--overwrite`` removing only its own files.

``check_writable_dir`` refuses an ``--out`` that is a file or cannot be written (without
leaving anything behind); ``results_dir`` refuses an existing results folder unless
``--overwrite``, and then removes only the files the script writes (``remove_matching``
of its patterns, ``matching_files``). Shared by the evaluation and training scripts.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path


def check_writable_dir(out: Path, flag: str = "--out") -> None:
    """Refuse an ``out`` that is a file, or that cannot be created or written; leaves nothing behind.

    Tries for real (creates the missing directories and a probe file, then removes them),
    because permission bits do not tell for root or for read-only and virtual file systems.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{flag} {out} is a file, not a directory")
    missing, probe = [], out
    while not probe.exists():
        missing.append(probe)
        if probe.parent == probe:
            break
        probe = probe.parent
    created = []
    try:
        for directory in reversed(missing):
            directory.mkdir()
            created.append(directory)
        fd, tmp = tempfile.mkstemp(dir=out, prefix=".barswarm-probe-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise ValueError(f"{flag} {out} is not writable: {exc.strerror or exc}") from None
    finally:
        for directory in reversed(created):
            try:
                directory.rmdir()
            except OSError:
                pass


def matching_files(out: Path, patterns) -> list[Path]:
    """Files and directories under ``out`` whose path relative to it (``a/b``) fully matches a pattern.

    A pattern is a regular expression; one ending in ``/`` names a whole directory tree
    that the tool writes (it is not descended into). Deepest paths first.
    """
    out = Path(out)
    files = [re.compile(p) for p in patterns if not p.endswith("/")]
    trees = [re.compile(p[:-1]) for p in patterns if p.endswith("/")]
    found = []
    for root, dirs, names in os.walk(out):
        rel_root = Path(root).relative_to(out)
        for d in list(dirs):
            rel = (rel_root / d).as_posix()
            if any(t.fullmatch(rel) for t in trees):
                found.append(Path(root) / d)
                dirs.remove(d)
        for name in names:
            rel = (rel_root / name).as_posix()
            if any(f.fullmatch(rel) for f in files):
                found.append(Path(root) / name)
    return sorted(found, key=lambda p: (-len(p.parts), str(p)))


def remove_matching(out: Path, patterns) -> list[Path]:
    """Delete what ``matching_files`` finds, then the directories this leaves empty (never ``out``)."""
    import shutil

    out = Path(out).resolve()
    removed = matching_files(out, patterns)
    parents = set()
    for path in removed:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
        parents.update(p for p in path.parents if p != out and out in p.parents)
    for directory in sorted(parents, key=lambda p: -len(p.parts)):
        try:
            directory.rmdir()  # only if empty: files of others stay, and so does their folder
        except OSError:
            pass
    return removed


def results_dir(out: Path, overwrite: bool, patterns, flag: str = "--out") -> None:
    """Check that results may be written to ``out``; with ``overwrite`` remove the old results (only ``patterns``).

    Refuses a file, an unwritable path and, without ``overwrite``, a directory that is not empty.
    """
    out = Path(out)
    check_writable_dir(out, flag)
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise ValueError(
                f"{flag} {out} is not empty: choose a new directory, or --overwrite to replace the results "
                "written there (other files are kept)"
            )
        remove_matching(out, patterns)
