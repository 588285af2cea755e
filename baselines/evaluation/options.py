"""Command-line options that every evaluation command shares (``barswarm-eval``, ``training.compare``).

``add_run_options`` adds ``--episodes``, ``--seed``, ``--sizes``, ``--env``, ``--out``,
``--overwrite`` and ``--no-progress`` with one meaning everywhere; the commands add
their own (which policies, which env) around them. ``check_run_options`` validates them
the same way for every command and every mode (one setting or ``--sizes``), before any
command touches ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: First evaluation seed of every command: held out, below the training seeds (``training.core.seeds``).
HELD_OUT_SEED = 1000


def check_run_options(args) -> list[int] | None:
    """Refuse bad ``--episodes``, ``--seed``, ``--sizes`` (``ValueError``, one line); the sizes, or None."""
    from .command_line import check_seed
    from .sizes import parse_sizes

    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} is invalid: must be >= 1")
    check_seed(args.seed)
    return None if args.sizes is None else parse_sizes(args.sizes)


def add_run_options(p: argparse.ArgumentParser, episodes: int, out_required: bool) -> None:
    p.add_argument("--episodes", type=int, default=episodes, help="episodes (seeds) per policy (default: %(default)s)")
    p.add_argument(
        "--seed", type=int, default=HELD_OUT_SEED, help="first seed; episode k uses seed + k (default: %(default)s)"
    )
    p.add_argument("--sizes", default=None, help="evaluate at these swarm sizes, e.g. 3,10,30,100 (sized_kwargs(N))")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="any config field, repeatable")
    out_help = "output directory (new or empty): summary files and plots"
    p.add_argument("--out", type=Path, required=out_required, default=None, help=out_help)
    p.add_argument("--overwrite", action="store_true", help="replace the results in a non-empty --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
