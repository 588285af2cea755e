"""The packages stack as barswarm_env -> baselines -> training -> benchmarks: no upward import, no import loop.

Every ``import`` statement of every ``.py`` file of the four packages counts, including lazy
imports inside functions and imports under ``if TYPE_CHECKING:`` (read with ``ast``, nothing is
imported), and so does every import string: a string literal ``"pkg.mod"`` or ``"pkg.mod:Name"``
that names a project module (given to ``importlib.import_module``, a registry or an entry point
imports that module as surely as an import statement). A module may import its own layer or any
lower one, and no module may reach itself again along these edges (a module's implicit import of
its parent package is not an edge: Python imports the parent first by itself).
"""

from __future__ import annotations

import ast

import pytest

from tests.support.hang import HANG_TIMEOUT  # noqa: E402
from tests.support.import_graph import GRAPH, LAYERS, MODULES, ROOT, cycles, imports_in, layer  # noqa: E402


def test_the_walk_sees_lazy_and_relative_imports():
    # the checker itself: a lazy relative import inside a function is an edge
    assert "training.sb3.policy" in GRAPH["training.loading"]  # load_policy imports it inside the function
    assert "barswarm_env" in GRAPH["baselines.swarm_law"] or any(
        m.startswith("barswarm_env") for m in GRAPH["baselines.swarm_law"]
    )
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_walk_follows_import_strings_and_type_checking_imports():
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from .config import BarSwarmConfig\n"
        "PLUGINS = {'a': 'barswarm_env.embodiments.bar', 'b': 'baselines.unicycle:UnicycleExpert'}\n"
        "NOT_MODULES = ('numpy.linalg', 'see barswarm_env.config', 'barswarm_env.nowhere', 'x.y:z')\n"
    )
    found = imports_in(source, "barswarm_env.capacity")
    assert found == {"barswarm_env.config", "barswarm_env.embodiments.bar", "baselines.unicycle"}
    # the package's own registries: their import strings are edges
    assert "barswarm_env.embodiments.unicycle.embodiment" in GRAPH["barswarm_env.embodiments"]
    assert "barswarm_env.scenarios.orchard.scenario" in GRAPH["barswarm_env.scenarios.registry"]
    assert "baselines.orchard_expert" in GRAPH["baselines.experts"]


def test_config_is_a_leaf_of_data_and_field_checks():
    """config.py imports nothing of the package but the field checks and the consensus modes' names."""
    assert GRAPH["barswarm_env.config"] <= {"barswarm_env.field_checks", "barswarm_env.consensus"}
    assert GRAPH["barswarm_env.field_checks"] == set() and GRAPH["barswarm_env.consensus"] == set()


@pytest.mark.parametrize("package", LAYERS)
def test_no_upward_import(package):
    upward = sorted(
        f"{m} imports {t}"
        for m, targets in GRAPH.items()
        if m.split(".")[0] == package
        for t in targets
        if layer(t) > layer(m)
    )
    assert not upward, "imports against barswarm_env -> baselines -> training -> benchmarks: " + "; ".join(upward)


@pytest.mark.parametrize("package", LAYERS)
def test_no_import_loop(package):
    found = [c for c in cycles(GRAPH) if any(m.split(".")[0] == package for m in c)]
    assert not found, "import loops: " + "; ".join(" <-> ".join(c) for c in found)


# ------------------------------------------------------------- the pretrained policy, registered from above
def test_importing_training_registers_the_pretrained_policy():
    import training
    from baselines.policies import POLICIES

    assert "pretrained" in POLICIES and "pretrained_set" in POLICIES and training.PRETRAINED_SET_DIR.is_dir()
    assert "pretrained_mlp" in POLICIES and training.PRETRAINED_MLP_DIR.is_dir()


def test_pyproject_names_the_module_that_registers_pretrained():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["entry-points"]["barswarm.policies"] == {"pretrained": "training.pretrained_policy"}


def test_the_entry_point_brings_pretrained_to_an_eval_that_never_imports_training(tmp_path):
    """What an install from this pyproject.toml gives barswarm-eval (a dist-info in tmp_path stands in for it)."""
    import os
    import subprocess
    import sys

    info = tmp_path / "barswarm-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: barswarm\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[barswarm.policies]\npretrained = training.pretrained_policy\n")
    code = (
        "import sys; from baselines.policies import POLICIES, make_policy; "
        "assert 'training' not in sys.modules; names = list(POLICIES); "
        "print(names, 'training' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert all(f"'{name}'" in proc.stdout for name in ("pretrained", "pretrained_set", "pretrained_mlp"))
    assert proc.stdout.strip().endswith("True")


# ------------------------------------------------------------- module shape of training/
def test_no_module_getattr_in_the_packages():
    """Names are defined where they are looked up; no module builds its attributes lazily (PEP 562)."""
    found = [
        m
        for m, path in MODULES.items()
        if any(isinstance(n, ast.FunctionDef) and n.name == "__getattr__" for n in ast.parse(path.read_text()).body)
    ]
    assert not found, f"module __getattr__ in {found}"
