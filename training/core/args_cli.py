"""Command lines built from an arguments dataclass: one flag per field, help and type from the field itself.

``training.train`` (``TrainArgs``) and ``training.rllib_train`` (``RLlibArgs``) declare
every option once, as a dataclass field made with ``arg(default, "help text")`` (the help
sits in ``field(metadata={"help": ...})``). ``dataclass_parser`` builds a plain argparse
parser from ``dataclasses.fields`` and the real annotations (``typing.get_type_hints``):
``bool`` is ``--x/--no-x``, ``int``/``float``/``str`` (optionally ``| None``) take one value,
``list[int]`` several, ``list[str]`` is repeatable (``--env KEY=VALUE``). Its namespace holds
only the options given on the command line, so ``--resume`` can tell them from the defaults.
Float options take finite numbers only (``nan`` and ``inf`` are refused by the parser), and a
parse error is one line on stderr with exit status 2
(``baselines.evaluation.command_line.OneLineParser``).

Adding an option is one field: ``new_option: int = arg(3, "what it does")``.

Plain argparse rather than tyro: no extra dependency, and it keeps the one-line error
style and the "given on the command line" set that ``--resume`` needs.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing

from baselines.evaluation.command_line import OneLineParser, finite_float

_SCALARS = {int: int, float: finite_float, str: str}


def arg(default=dataclasses.MISSING, help: str = "", *, metavar: str | None = None, factory=None):  # noqa: A002
    """A dataclass field with its command-line help (``default``, or ``factory`` for lists)."""
    metadata = {"help": " ".join(help.split())}
    if metavar:
        metadata["metavar"] = metavar
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def field_docs(cls) -> dict[str, str]:
    """The help text of every field of ``cls`` (its ``metadata["help"]``)."""
    return {f.name: f.metadata.get("help", "") for f in dataclasses.fields(cls)}


def field_types(cls) -> dict[str, object]:
    """The resolved annotation of every field (``typing.get_type_hints``, so ``from __future__`` strings resolve)."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def split_optional(kind) -> tuple[object, bool]:
    """``int | None`` -> ``(int, True)``; ``int`` -> ``(int, False)``."""
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(kind) if a is not type(None)]
        if len(members) == 1 and len(typing.get_args(kind)) == 2:
            return members[0], True
    return kind, False


def type_name(kind) -> str:
    """``int``, ``float | None``, ``list[int]``: an annotation as written in the dataclass."""
    return kind.__name__ if isinstance(kind, type) and not typing.get_args(kind) else str(kind).replace("typing.", "")


def value_fits(kind, value) -> bool:
    """Does a JSON ``value`` (e.g. from a saved config.json) fit the annotation ``kind``?"""
    kind, optional = split_optional(kind)
    if value is None:
        return optional
    if typing.get_origin(kind) is list:
        (item,) = typing.get_args(kind)
        return isinstance(value, list) and all(value_fits(item, v) for v in value)
    if kind is bool:
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    if kind is float:
        return isinstance(value, (int, float))
    if kind in (int, str):
        return isinstance(value, kind)
    return True  # a kind this check does not know: the trainer's validation decides


def _add(p: argparse.ArgumentParser, f: dataclasses.Field, kind, help_: str) -> None:
    flag = "--" + f.name.replace("_", "-")
    base, _ = split_optional(kind)
    metavar = f.metadata.get("metavar")
    if base is bool:
        p.add_argument(flag, action=argparse.BooleanOptionalAction, help=help_)
    elif typing.get_origin(base) is list:
        (item,) = typing.get_args(base)
        if item is str:  # repeatable: --env A=1 --env B=2
            p.add_argument(flag, action="append", metavar=metavar or "VALUE", help=help_)
        else:
            p.add_argument(flag, type=_SCALARS[item], nargs="+", metavar=metavar, help=help_)
    elif base in _SCALARS:
        p.add_argument(flag, type=_SCALARS[base], metavar=metavar, help=help_)
    else:
        raise TypeError(f"{f.name}: annotation {kind!r} has no command-line form (use bool, int, float, str, list)")


def dataclass_parser(cls, prog: str, description: str, choices: dict[str, list[str]] | None = None):
    """A parser with ``--field-name`` per field of ``cls``; ``choices`` lists allowed values in a field's help.

    Absent options stay out of the namespace (``argparse.SUPPRESS``).
    """
    p = OneLineParser(prog=prog, description=description, argument_default=argparse.SUPPRESS)
    defaults, choices, kinds = cls(), choices or {}, field_types(cls)
    for f in dataclasses.fields(cls):
        doc = f.metadata.get("help", "")
        if f.name in choices:
            doc = f"{doc}: {', '.join(choices[f.name])}"
        _add(p, f, kinds[f.name], f"{doc} (default: {getattr(defaults, f.name)})")
    return p


def parse_given(cls, parser: argparse.ArgumentParser, argv=None):
    """(``cls`` of the arguments, the names given on the command line)."""
    given = vars(parser.parse_args(argv))
    return cls(**given), set(given)
