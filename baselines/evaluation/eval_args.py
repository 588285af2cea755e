"""What ``barswarm-eval`` accepts and writes: its options, policy names, env overrides, output files.

Shared by the two modes of the command, ``baselines.evaluate`` (one setting) and
``baselines.size_sweep`` (``--sizes``), so that neither imports the other.
"""

from __future__ import annotations

import argparse

from baselines.policies import DEFAULT_POLICIES, POLICIES, SHIELD_SUFFIX, base_name

from .command_line import OneLineParser, parse_env_overrides
from .field_sweep import FIELD_SWEEP_FILES
from .options import add_run_options
from .sizes import SWEEP_FILES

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
        help="degradation curves: run every value of one config field (baselines.field_sweep); with --sizes per size",
    )
    p.add_argument(
        "--shield",
        action="store_true",
        help=f"every policy wears the safety filter (named <policy>{SHIELD_SUFFIX}; docs/safety-filter.md)",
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
