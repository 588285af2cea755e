"""Shared output of the benchmark scripts: the result as JSON on stdout and, if asked, in a file."""

from __future__ import annotations

import json
import os
import platform


def machine() -> dict:
    """What the numbers were measured on."""
    return {"python": platform.python_version(), "processor": platform.processor(), "cpus": os.cpu_count()}


def emit_json(result: dict, out: str | None) -> None:
    text = json.dumps(result, indent=2)
    print(text)
    if out:
        with open(out, "w") as fh:
            fh.write(text)
