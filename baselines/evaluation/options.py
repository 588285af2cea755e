"""The options of the evaluation commands: those every command shares, and ``barswarm-eval``'s own.

``add_run_options`` adds ``--episodes``, ``--seed``, ``--sizes``, ``--env``, ``--out``,
``--overwrite`` and ``--no-progress`` with one meaning everywhere (``barswarm-eval`` and
``training.compare``); ``check_run_options`` validates them the same way for every command
and every mode (one setting or ``--sizes``), before any command touches ``--out``.

``build_parser`` is ``barswarm-eval``'s command line (its three modes, ``cli``): which policies
(``parse_policies``: ``baselines.policies`` names, each also as ``<name>+shield``), which env
(``env_kwargs``), and what it writes into ``--out`` (``RESULT_FILES``, the patterns that
``--overwrite`` removes).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from barswarm_env.overrides import parse_env_overrides
from baselines.policies import DEFAULT_POLICIES, POLICIES, SHIELD_SUFFIX, base_name

from .command_line import OneLineParser, check_seed
from .field_sweep import FIELD_SWEEP_FILES
from .sizes import SWEEP_FILES, parse_sizes

#: First evaluation seed of every command: held out, below the training seeds (``training.core.seeds``).
HELD_OUT_SEED = 1000


def check_run_options(args) -> list[int] | None:
    """Refuse bad ``--episodes``, ``--seed``, ``--sizes`` (``ValueError``, one line); the sizes, or None."""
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


#: ``barswarm-eval``: its name in messages, its description.
PROG = "barswarm-eval"
DESCRIPTION = "Scripted evaluation: the project's main job (``python -m baselines.evaluate``, ``barswarm-eval``)."
EPISODES_NAME = "episodes.jsonl"
#: What the evaluation writes into --out (patterns; --overwrite removes only these).
RESULT_FILES = (
    r"summary\.(json|csv|md)",
    r"episodes\.jsonl",
    r"fig1_.+\.png",
    r"comparison\.png",
    r"episode_.+\.gif",
    *SWEEP_FILES,
    *FIELD_SWEEP_FILES,
)
#: Frames per second of the ``--gif`` animation.
GIF_FPS = 20
#: Most worker processes ``barswarm-eval`` uses by default (``--workers``): each policy's episodes, and each
#: figure, in one of them; fewer when this process may run on fewer CPUs (``default_workers``).
DEFAULT_MAX_WORKERS = 2


def default_workers() -> int:
    """``--workers``' default: ``DEFAULT_MAX_WORKERS``, or the CPUs this process may run on if fewer (at least 1)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux: no affinity mask
        cpus = os.cpu_count() or 1
    return max(1, min(DEFAULT_MAX_WORKERS, cpus))


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description=DESCRIPTION)
    p.add_argument(
        "--policies",
        default=",".join(DEFAULT_POLICIES),
        help=f"comma-separated, from: {', '.join(POLICIES)} (default: %(default)s)",
    )
    p.add_argument("--scenario", default="paper_simulation", help="scenario preset (default: %(default)s)")
    p.add_argument("--n-bars", type=int, default=None, help="override the scenario's number of bars")
    p.add_argument("--topology", default=None, help="complete | ring | random | proximity")
    p.add_argument("--consensus", default=None, help="paper | nematic | none")
    p.add_argument("--gif", action="store_true", help="with --out: animate the first episode of the first policy")
    p.add_argument(
        "--sweep",
        default=None,
        metavar="FIELD=V1,V2,...",
        help="degradation curves: run every value of one config field (baselines.evaluation.field_sweep), per --sizes",
    )
    p.add_argument(
        "--shield",
        action="store_true",
        help=f"every policy wears the safety filter (named <policy>{SHIELD_SUFFIX}; docs/safety-filter.md)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=default_workers(),
        help="processes running the policies' episodes and drawing the figures; the results do not depend on it"
        f" (default: {DEFAULT_MAX_WORKERS}, or the CPUs available if fewer: %(default)s here)",
    )
    add_run_options(p, episodes=5, out_required=False)
    return p


def env_kwargs(args) -> dict:
    kwargs = {"scenario": args.scenario, **parse_env_overrides(args.env)}
    for key in ("n_bars", "topology", "consensus"):
        if getattr(args, key) is not None:
            kwargs[key] = getattr(args, key)
    return kwargs


def parse_policies(text: str, shield: bool = False) -> list[str]:
    """``--policies`` as a list of known names (``shield``: each with ``+shield``); a clear ValueError otherwise."""
    policies = [p.strip() for p in text.split(",") if p.strip()]
    if not policies:
        raise ValueError(f"--policies {text!r} names no policy: choose from {', '.join(POLICIES)}")
    for name in policies:
        if base_name(name) not in POLICIES:
            raise ValueError(
                f"unknown policy {name!r}: choose from {', '.join(POLICIES)} (each also as <name>{SHIELD_SUFFIX})"
            )
    if shield:
        policies = [p if p != base_name(p) else p + SHIELD_SUFFIX for p in policies]
    return policies
