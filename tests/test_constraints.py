"""The committed constraints (the tested versions) satisfy pyproject's ranges, and both set-up commands use them.

Oracle: ``packaging``'s own requirement and specifier parsing (what pip uses), applied to
``pyproject.toml``'s ranges and to ``constraints.txt``'s exact versions.
"""

import re
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - the dev extra installs tomli on 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
CONSTRAINTS = ROOT / "constraints.txt"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)$")


def _pins() -> dict[str, str]:
    pins = {}
    for line in CONSTRAINTS.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        match = PIN.match(line.strip())
        assert match, f"constraints.txt: {line!r} is not an exact pin NAME==VERSION"
        pins[canonicalize_name(match[1])] = match[2]
    return pins


def _requirements() -> list[tuple[str, Requirement]]:
    project = PYPROJECT["project"]
    found = [("dependencies", Requirement(text)) for text in project["dependencies"]]
    for extra, texts in project["optional-dependencies"].items():
        found += [(f"[{extra}]", Requirement(text)) for text in texts]
    own = canonicalize_name(project["name"])
    # a marker that is false here (tomli on Python >= 3.11) installs nothing, so nothing is pinned for it
    return [
        (where, req)
        for where, req in found
        if canonicalize_name(req.name) != own and (req.marker is None or req.marker.evaluate())
    ]


@pytest.mark.parametrize("where,req", _requirements(), ids=lambda x: str(x))
def test_every_range_of_pyproject_is_pinned_inside_it(where, req):
    pins = _pins()
    name = canonicalize_name(req.name)
    assert name in pins, f"{where}: {req} has no pin in constraints.txt"
    assert req.specifier.contains(pins[name], prereleases=True), (
        f"{where}: constraints.txt pins {req.name}=={pins[name]}, outside pyproject's range {req}"
    )


def test_the_torch_pin_respects_the_gnn_cap():
    """The known break: torch_geometric 2.8.1 cannot be imported on torch 2.16; the pinned torch is below it."""
    gnn = [Requirement(t) for t in PYPROJECT["project"]["optional-dependencies"]["gnn"]]
    (torch,) = [r for r in gnn if r.name == "torch"]
    assert not torch.specifier.contains("2.16.0")
    assert torch.specifier.contains(_pins()["torch"])


def test_both_setup_commands_and_ci_install_with_the_constraints():
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```bash\n(.+?)\n```", section)
    assert len(commands) == 2
    for command in commands:
        assert "pip install -e" in command and "-c constraints.txt" in command, command
    assert "-c constraints.txt" in (ROOT / ".ci" / "run").read_text()
