"""``python -m baselines.evaluate`` and ``barswarm-eval``: the scripted evaluation (``baselines.evaluation.cli``)."""

from __future__ import annotations

import sys

from .evaluation.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
