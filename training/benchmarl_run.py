"""``python -m training.benchmarl_run``: BenchMARL's command (``training.benchmarl.run``, ``barswarm-benchmarl``)."""

from __future__ import annotations

from .benchmarl.run import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
