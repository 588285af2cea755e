"""Env config overrides from text: ``--env KEY=VALUE`` of every command line, parsed next to the config.

``parse_env_overrides(["n_bars=5", "topology=ring"])`` is ``{"n_bars": 5, "topology": "ring"}``;
``make_config(**overrides)`` then checks the keys and values (``barswarm_env.config``).
"""

from __future__ import annotations

import json


def parse_env_overrides(pairs: list[str]) -> dict:
    """``["n_bars=5", "topology=ring"]`` -> ``{"n_bars": 5, "topology": "ring"}``.

    Values are parsed as JSON when they can be (numbers, lists, true/false), else kept as strings.
    """
    out = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--env {pair!r} is invalid: expected KEY=VALUE, e.g. --env n_bars=5")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[key.strip()] = value
    return out
