"""docs/ stays true: the config table matches the dataclass, links resolve, no file cites what the project lacks,
and the reference pages (docs/*.md) leave commit hashes, scratch paths and machine loads to the studies
(docs/results/)."""

import dataclasses
import pathlib
import re

import pytest

from barswarm_env import BarSwarmConfig

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
STUDIES = sorted((ROOT / "docs" / "results").glob("*.md"))
PAGES = [ROOT / "README.md", *DOCS, *STUDIES]
SOURCE_DIRS = ("barswarm_env", "baselines", "training", "benchmarks", "tests")
PROJECT_FILES = [p for d in SOURCE_DIRS for p in (ROOT / d).rglob("*.py")]


def test_config_table_matches_dataclass_defaults():
    text = (ROOT / "docs" / "environment.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", text, flags=re.MULTILINE))
    for f in dataclasses.fields(BarSwarmConfig):
        assert f.name in rows, f"config field {f.name} missing from the table in docs/environment.md"
        documented = rows[f.name].strip().strip("`").strip('"')
        assert documented == str(f.default), f"{f.name}: docs say {documented}, code says {f.default}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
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


# What a reference page must leave to a study: a commit hash (7 to 40 hex digits with a letter and a digit),
# a scratch or machine-specific path, or the machine's load while something was measured.
STUDY_MATERIAL = {
    "a commit hash": re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b"),
    "a scratch path": re.compile(r"/tmp/|/work/|\.\./base\b"),
    "a load average": re.compile(r"load average", re.IGNORECASE),
}


@pytest.mark.parametrize("page", [ROOT / "README.md", *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_reference_pages_leave_hashes_scratch_paths_and_loads_to_the_studies(page):
    found = [
        f"line {n}: {kind} ({match.group(0)!r})"
        for n, line in enumerate(page.read_text().splitlines(), 1)
        for kind, pattern in STUDY_MATERIAL.items()
        for match in pattern.finditer(line)
    ]
    assert not found, f"{page.relative_to(ROOT)} is a reference page; move these to a study in docs/results/: {found}"


def test_the_study_material_patterns_catch_what_they_name():
    """The patterns above against hand-made lines, so that the test above cannot pass by matching nothing."""
    caught = {kind: bool(p.search(line)) for (kind, p), line in zip(STUDY_MATERIAL.items(), (
        "measured at commit `f02152c`", "--out /tmp/sp3/r1", "(load average 2-6)"))}
    assert all(caught.values()), caught
    for clean in ("seed 1000, 5e-7 m, 1000000 timesteps, 2026-12-20", "--out runs/ppo", "the load on the bars"):
        assert not any(p.search(clean) for p in STUDY_MATERIAL.values()), clean


def test_every_study_is_dated_and_listed_in_the_docs_index():
    index = (ROOT / "docs" / "README.md").read_text()
    for study in STUDIES:
        dated = re.fullmatch(r"\d{4}-\d{2}-\d{2}-[a-z0-9-]+\.md", study.name)
        assert dated, f"{study.name}: name it YYYY-MM-DD-topic.md"
        assert f"results/{study.name}" in index, f"docs/README.md does not list docs/results/{study.name}"
    for page in DOCS:
        if page.name != "README.md":
            assert f"]({page.name})" in index, f"docs/README.md does not list docs/{page.name}"
