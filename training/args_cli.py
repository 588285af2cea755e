"""Command lines built from an arguments dataclass: one flag per field, its docstring as the help.

``training.train`` (``TrainArgs``) and ``training.rllib_train`` (``RLlibArgs``) declare
every option once, as a dataclass field followed by its docstring; ``dataclass_parser``
turns that into an argparse parser whose namespace holds only the options given on
the command line, so ``--resume`` can tell them from the defaults. Float options take
finite numbers only (``nan`` and ``inf`` are refused by the parser), and a parse error
is one line on stderr with exit status 2 (``baselines.cli.OneLineParser``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect

from baselines.cli import OneLineParser, finite_float

_KINDS = {
    **{"int": int, "float": finite_float, "str": str},
    **{"int | None": int, "float | None": finite_float, "str | None": str},
}


def field_docs(cls) -> dict[str, str]:
    """Attribute docstrings (the string literal after each field) of a dataclass, whitespace folded."""
    body = ast.parse(inspect.getsource(cls)).body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
            docs[node.target.id] = " ".join(str(nxt.value.value).split())
    return docs


def dataclass_parser(cls, prog: str, description: str, choices: dict[str, list[str]] | None = None):
    """A parser with ``--field-name`` per field of ``cls``; ``choices`` lists allowed values in a field's help.

    bool fields are ``--x/--no-x``, ``env`` is repeatable ``KEY=VALUE``, ``list[int]`` fields take
    several values; absent options stay out of the namespace (``argparse.SUPPRESS``).
    """
    p = OneLineParser(prog=prog, description=description, argument_default=argparse.SUPPRESS)
    docs, defaults, choices = field_docs(cls), cls(), choices or {}
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        doc = docs.get(f.name, "")
        if f.name in choices:
            doc = f"{doc}: {', '.join(choices[f.name])}"
        help_ = f"{doc} (default: {getattr(defaults, f.name)})"
        if f.type in ("bool", bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, help=help_)
        elif f.name == "env":
            p.add_argument(flag, action="append", metavar="KEY=VALUE", help=help_)
        elif f.type == "list[int]":
            p.add_argument(flag, type=int, nargs="+", metavar="UNITS", help=help_)
        else:
            p.add_argument(flag, type=_KINDS[f.type], help=help_)
    return p


def parse_given(cls, parser: argparse.ArgumentParser, argv=None):
    """(``cls`` of the arguments, the names given on the command line)."""
    given = vars(parser.parse_args(argv))
    return cls(**given), set(given)
