"""Optional libraries in the tests: skipped when not installed, failed (never skipped) when broken.

``require("benchmarl")`` imports an optional library for a test module or a test. A library
that is not installed skips, naming the extra that brings it. A library that is installed but
cannot be imported (a release that broke against another one, say torch_geometric on a torch
without ``torch.jit.script``) raises ``BrokenOptionalLibrary``: ``tests/conftest.py`` turns it,
at a module's top level, into one failing test named after the library, so the rest of the
suite is still collected and runs; inside a test it is an ordinary failure.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import types

import pytest

#: The extra of ``pyproject.toml`` that installs each optional library the tests use.
EXTRA_OF = {
    "benchmarl": "benchmarl",
    "hydra": "benchmarl",
    "mpe2": "bench",
    "pygame": "render",
    "ray": "rllib",
    "stable_baselines3": "train",
    "supersuit": "train",
    "tensordict": "benchmarl",
    "torch": "train",
    "torch_geometric": "gnn",
    "torchrl": "benchmarl",
}

#: Import name -> distribution name, where they differ (for the version in the message).
DISTRIBUTION_OF = {"pygame": "pygame-ce", "stable_baselines3": "stable-baselines3", "hydra": "hydra-core"}


class BrokenOptionalLibrary(Exception):
    """An optional library is installed but its import fails (not an ImportError: pytest must not skip it)."""

    def __init__(self, name: str, version: str, cause: BaseException):
        self.library = name
        first_line = (str(cause).splitlines() or [""])[0]
        super().__init__(
            f"{name} {version} is installed but `import {name}` fails: {type(cause).__name__}: {first_line} "
            f"(its tests fail until the install is mended: see docs/install.md)"
        )


def installed_version(name: str) -> str | None:
    """The installed distribution's version for import name ``name``, or None when it is not installed."""
    try:
        return importlib.metadata.version(DISTRIBUTION_OF.get(name, name))
    except importlib.metadata.PackageNotFoundError:
        return None


def require(name: str) -> types.ModuleType:
    """Import optional library ``name``: skip when it is not installed, ``BrokenOptionalLibrary`` when broken."""
    version = installed_version(name)
    if version is None and importlib.util.find_spec(name) is None:
        extra = EXTRA_OF.get(name)
        hint = f' (pip install -e ".[{extra}]")' if extra else ""
        pytest.skip(f"{name} is not installed{hint}", allow_module_level=True)
    try:
        return importlib.import_module(name)
    except Exception as exc:  # any failure of an installed library is a failure, never a skip
        raise BrokenOptionalLibrary(name, version or "(version unknown)", exc) from exc
