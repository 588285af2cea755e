"""``python -m training.train``: the SB3 trainer (``training.sb3.train``, ``barswarm-train``)."""

from __future__ import annotations

import sys

from .sb3.train import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
