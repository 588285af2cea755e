"""docs/ stays true: the config table matches the dataclass, links resolve, no file cites what the project lacks."""

import dataclasses
import pathlib
import re

import pytest

from barswarm_env import BarSwarmConfig

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [ROOT / "README.md", *DOCS]
SOURCE_DIRS = ("barswarm_env", "baselines", "training", "benchmarks", "tests")
PROJECT_FILES = [p for d in SOURCE_DIRS for p in (ROOT / d).rglob("*.py")]


def test_config_table_matches_dataclass_defaults():
    text = (ROOT / "docs" / "environment.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", text, flags=re.MULTILINE))
    for f in dataclasses.fields(BarSwarmConfig):
        assert f.name in rows, f"config field {f.name} missing from the table in docs/environment.md"
        documented = rows[f.name].strip().strip("`").strip('"')
        assert documented == str(f.default), f"{f.name}: docs say {documented}, code says {f.default}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    for target in re.findall(r"\]\(([^)#\s]+)\)", page.read_text()):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.name} links to {target}, which does not exist"


@pytest.mark.parametrize("path", PAGES + PROJECT_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_file_cites_a_file_outside_the_project(path):
    text = path.read_text()
    # the names are assembled so that this file does not cite them either
    for name in ("PAPER" + "-NOTES", "DESIGN" + ".md", "../" + "shared", "shared" + "/paper"):
        assert name not in text, f"{path.relative_to(ROOT)} cites {name}, which is not part of the project"
