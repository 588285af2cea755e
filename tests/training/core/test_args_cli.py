"""training.core.args_cli: command lines from dataclass fields (metadata help, real annotations), not source text."""

from __future__ import annotations

import dataclasses

import pytest

from training.core.args_cli import arg, dataclass_parser, field_docs, parse_given, value_fits


@dataclasses.dataclass
class Options:
    count: int = arg(3, "how many")
    rate: float | None = arg(None, "a rate")
    name: str = arg("x", "a name")
    flag: bool = arg(True, "on or off")
    layers: list[int] = arg([4, 4], "layer sizes")
    env: list[str] = arg(factory=list, help="KEY=VALUE, repeatable", metavar="KEY=VALUE")


def test_flags_types_and_given_names_come_from_the_fields():
    parser = dataclass_parser(Options, "prog", "demo")
    args, given = parse_given(Options, parser, ["--rate", "0.5", "--no-flag", "--layers", "8", "2", "--env", "a=1"])
    assert args == Options(rate=0.5, flag=False, layers=[8, 2], env=["a=1"])
    assert given == {"rate", "flag", "layers", "env"}
    assert Options().layers == [4, 4] and Options().layers is not Options().layers  # a fresh list per instance
    help_text = " ".join(parser.format_help().split())
    assert "--count COUNT how many (default: 3)" in help_text and "--env KEY=VALUE" in help_text


def test_a_dataclass_without_source_text_gets_its_command_line():
    # made at run time: there is no source to read, only the fields
    made = dataclasses.make_dataclass("Made", [("steps", int, arg(5, "steps to take"))])
    args, given = parse_given(made, dataclass_parser(made, "prog", "demo"), ["--steps", "7"])
    assert args.steps == 7 and given == {"steps"} and field_docs(made) == {"steps": "steps to take"}


@pytest.mark.parametrize("argv", [["--count", "two"], ["--rate", "nan"], ["--rate", "inf"]])
def test_bad_values_are_one_line_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        dataclass_parser(Options, "prog", "demo").parse_args(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("prog: error: ")


def test_an_annotation_without_a_command_line_form_names_the_field():
    made = dataclasses.make_dataclass("Bad", [("table", dict, dataclasses.field(default_factory=dict))])
    with pytest.raises(TypeError, match="table"):
        dataclass_parser(made, "prog", "demo")


@pytest.mark.parametrize(
    ("kind", "value", "fits"),
    [
        (int, 3, True),
        (int, True, False),
        (int, "3", False),
        (float, 2, True),
        (float | None, None, True),
        (int, None, False),
        (list[int], [1, 2], True),
        (list[int], [1, "2"], False),
        (bool, 1, False),
        (str, "a", True),
    ],
)
def test_saved_values_are_checked_against_the_real_annotation(kind, value, fits):
    assert value_fits(kind, value) is fits
