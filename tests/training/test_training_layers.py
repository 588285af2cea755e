"""training/ stacks as core -> one of sb3, rllib, benchmarl -> the modules above them: no trainer imports another.

Every ``import`` of every ``.py`` file under ``training/`` counts: lazy ones inside functions,
those under ``if TYPE_CHECKING:``, relative ones (resolved) and import strings (a string
constant that is a dotted ``training...`` module path, optionally ``:name``), read with
``ast`` (nothing is imported). A trainer (``training.sb3``, ``training.rllib``,
``training.benchmarl``) may import itself, ``training.core`` and anything outside
``training``; ``training.core`` imports no trainer and nothing above it. The modules above
(``training.loading``, ``training.compare``, ...) may import every trainer.
"""

from __future__ import annotations

import pytest

from tests.support.import_graph import GRAPH, IMPORT_STRING, ROOT
from tests.support.import_graph import MODULES as ALL_MODULES

TRAINING = ROOT / "training"
TRAINERS = ("sb3", "rllib", "benchmarl")
CORE = "core"


MODULES = {m: p for m, p in ALL_MODULES.items() if m == "training" or m.startswith("training.")}


def imported(module: str) -> set[str]:
    """The ``training`` modules that ``module`` imports (``import_graph.GRAPH``: statements and import strings)."""
    return {name for name in GRAPH[module] if name == "training" or name.startswith("training.")}


def part_of(name: str) -> str | None:
    """The trainer or ``core`` a dotted ``training`` name belongs to; None for the modules above them."""
    parts = name.split(".")
    if len(parts) > 1 and parts[1] in (*TRAINERS, CORE) and f"training.{parts[1]}" in MODULES:
        return parts[1]
    return None


def offending(package: str) -> list[str]:
    """``module imports name`` for every import of ``training.<package>`` outside what it may import."""
    allowed = {package, CORE}
    out = []
    for module in MODULES:
        if part_of(module) != package:
            continue
        for name in sorted(imported(module)):
            if name in ("training", "training.__init__"):
                out.append(f"{module} imports {name} (the package above the trainers)")
            elif part_of(name) not in allowed:
                out.append(f"{module} imports {name}")
    return out


def test_the_walk_sees_relative_lazy_and_string_imports():
    # the checker itself, on modules whose imports are known
    assert "training.core.layout" in imported("training.rllib.policy")  # from ..core.layout import LayoutChecked
    assert "training.sb3.policy" in imported("training.loading")  # a lazy relative import inside a function
    assert part_of("training.sb3.policy.LayoutChecked") == "sb3" and part_of("training.loading") is None
    assert IMPORT_STRING.match("training.sb3.train:main") and not IMPORT_STRING.match("training.sb3 is the trainer")
    assert "training.sb3.train" in GRAPH["training.train"]  # the thin entry's import


def test_every_trainer_and_the_core_is_a_package():
    for name in (*TRAINERS, CORE):
        assert (TRAINING / name / "__init__.py").is_file(), f"training/{name}/ is not a package"


@pytest.mark.parametrize("trainer", TRAINERS)
def test_a_trainer_imports_only_itself_and_the_core(trainer):
    found = offending(trainer)
    assert not found, f"training.{trainer} may import only itself and training.core: " + "; ".join(found)


def test_the_core_imports_no_trainer():
    found = offending(CORE)
    assert not found, "training.core may import only itself: " + "; ".join(found)
