"""Command-line errors shared by the evaluation and training scripts: one line on stderr, exit status 2.

``OneLineParser`` prints argparse's own errors that way (no usage block), and the
scripts print their ``ValueError``s with ``fail``. ``finite_float`` is the argparse type
of a finite number, ``check_seed`` refuses seeds numpy cannot take. The output folders
of the scripts are checked by ``out_dirs``.

These helpers live here, in the lowest package that has a command line: ``baselines`` and
``training`` (one layer up) import them; ``barswarm_env`` has no command line and needs none.
"""

from __future__ import annotations

import argparse
import math
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``prog: error: message (see --help)``, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())} (see --help)\n")


def finite_float(text: str) -> float:
    """argparse type: a finite float (``nan``, ``inf`` and ``1e999`` are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: must be a finite number")
    return value


def fail(prog: str, exc) -> int:
    """Print ``exc`` as one line ``prog: error: ...`` on stderr; return exit status 2."""
    print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return 2


def check_seed(seed: int, flag: str = "--seed") -> None:
    """Seeds are non-negative integers (numpy's ``SeedSequence`` refuses negative ones)."""
    if seed < 0:
        raise ValueError(f"{flag}={seed} is invalid: must be >= 0")
