"""The packages stack as barswarm_env -> baselines -> training -> benchmarks: no upward import, no import cycle.

Every ``import`` statement of every ``.py`` file of the four packages counts, including lazy
imports inside functions and ``TYPE_CHECKING`` blocks (read with ``ast``, nothing is imported).
A module may import its own layer or any lower one. An import cycle between modules is refused
at any layer, lazy or not; only imports under ``if TYPE_CHECKING:`` (annotations, never run)
are left out of the cycle check (a module's implicit import of its parent package is not an
edge either: Python imports the parent first by itself).
"""

from __future__ import annotations

import ast
import pathlib

import pytest

from tests.hang import HANG_TIMEOUT  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYERS = ("barswarm_env", "baselines", "training", "benchmarks")


def module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for layer in LAYERS for p in sorted((ROOT / layer).rglob("*.py"))}


def _resolve(name: str) -> str | None:
    """The project module that ``import name`` loads (the longest known prefix), or None for outside ones."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in MODULES:
            return candidate
        parts.pop()
    return None


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` blocks."""
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                inside.update(id(n) for n in ast.walk(child))
    return inside


def imports_of(module: str, type_only: bool = True) -> set[str]:
    """Project modules imported anywhere in ``module`` (relative imports resolved; ``type_only``:
    also those under ``if TYPE_CHECKING:``)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    tree = ast.parse(path.read_text(), str(path))
    skipped = set() if type_only else _type_checking_nodes(tree)
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            # "from pkg import sub" imports the submodule pkg.sub when there is one
            names = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in MODULES else stem for a in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name)
            if target is not None and target != module:
                found.add(target)
    return found


GRAPH = {m: imports_of(m) for m in MODULES}
#: The imports that run: what an import cycle is made of.
RUNTIME_GRAPH = {m: imports_of(m, type_only=False) for m in MODULES}


def layer(module: str) -> int:
    return LAYERS.index(module.split(".")[0])


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_walk_sees_lazy_and_relative_imports():
    # the checker itself: a lazy relative import inside a function is an edge
    assert "training.sb3.policy" in GRAPH["training.loading"]  # load_policy imports it inside the function
    assert "barswarm_env" in GRAPH["baselines.swarm_law"] or any(
        m.startswith("barswarm_env") for m in GRAPH["baselines.swarm_law"]
    )
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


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
def test_no_import_cycle(package):
    found = [c for c in cycles(RUNTIME_GRAPH) if any(m.split(".")[0] == package for m in c)]
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


# ------------------------------------------------------------- the pretrained policy, registered from above
def test_importing_training_registers_the_pretrained_policy():
    import training
    from baselines.policies import POLICIES

    assert "pretrained" in POLICIES and training.PRETRAINED_DIR.is_dir()
    assert "pretrained_set" in POLICIES and training.PRETRAINED_SET_DIR.is_dir()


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
    assert "'pretrained'" in proc.stdout and "'pretrained_set'" in proc.stdout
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


MAX_LINES = 400


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_are_short_or_say_why(module):
    path = MODULES[module]
    n_lines = len(path.read_text().splitlines())
    docstring = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert n_lines <= MAX_LINES or f"longer than {MAX_LINES} lines because" in docstring.lower(), (
        f"{path.relative_to(ROOT)} has {n_lines} lines and its docstring gives no reason"
    )
