"""``python -m training.rllib_train``: the RLlib trainer (``training.rllib.train``, ``barswarm-rllib``)."""

from __future__ import annotations

import sys

from .rllib.train import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
