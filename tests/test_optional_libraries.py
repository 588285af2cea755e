"""One broken optional library fails its own tests, names itself, and hides nothing else.

Oracle: pytest itself, run in a child process with a broken ``benchmarl`` stub first on the
path (what a release that breaks at import looks like: torch_geometric on torch 2.16 raised
``AttributeError`` from inside ``import benchmarl``).
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.hang import HANG_TIMEOUT
from tests.support.optional import BrokenOptionalLibrary, installed_version, require

ROOT = Path(__file__).resolve().parents[1]
SIMULATED = "module 'torch.jit' has no attribute 'script' (simulated)"


def _broken_stub(tmp_path: Path, name: str) -> Path:
    package = tmp_path / name
    package.mkdir()
    (package / "__init__.py").write_text(f"raise AttributeError({SIMULATED!r})\n")
    return tmp_path


def _pytest_with_stub(stub_dir: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(stub_dir)}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=HANG_TIMEOUT)


def test_a_broken_benchmarl_fails_its_tests_naming_it_and_the_others_still_run(tmp_path):
    stub = _broken_stub(tmp_path, "benchmarl")
    result = _pytest_with_stub(stub, "tests/training/benchmarl/test_benchmarl.py", "tests/test_readme.py")
    out = result.stdout
    assert result.returncode == 1, out + result.stderr
    assert "Interrupted" not in out and "error" not in out.splitlines()[-1]
    assert "1 failed, 2 passed" in out.splitlines()[-1]
    version = installed_version("benchmarl") or "(version unknown)"
    assert f"benchmarl {version} is installed but `import benchmarl` fails: AttributeError" in out
    assert "simulated" in out


def test_a_broken_benchmarl_leaves_every_other_module_collected(tmp_path):
    stub = _broken_stub(tmp_path, "benchmarl")
    result = _pytest_with_stub(stub, "--collect-only", "-m", "")
    out = result.stdout
    assert result.returncode == 0, out + result.stderr
    stand_ins = [line for line in out.splitlines() if line.endswith("::import benchmarl")]
    # one stand-in per test module that requires benchmarl, and none for the others
    needing = sorted(
        path.relative_to(ROOT).as_posix()
        for path in (ROOT / "tests").rglob("test_*.py")
        if re.search(r'^\w.*require\("benchmarl"\)', path.read_text(), re.M)  # a module-level require
    )
    assert len(needing) >= 2 and sorted(line.split("::")[0] for line in stand_ins) == needing
    assert "error" not in out.splitlines()[-1]
    assert "tests/barswarm_env/test_geometry.py::" in out and "tests/training/sb3/test_training.py::" in out


def test_require_skips_a_library_that_is_not_installed():
    with pytest.raises(pytest.skip.Exception, match="not installed"):
        require("barswarm_no_such_library")


def test_require_fails_an_installed_library_that_cannot_be_imported(tmp_path, monkeypatch):
    stub = _broken_stub(tmp_path, "barswarm_broken_library")
    monkeypatch.syspath_prepend(str(stub))
    with pytest.raises(BrokenOptionalLibrary, match="barswarm_broken_library .* AttributeError: module 'torch.jit'"):
        require("barswarm_broken_library")
    assert not issubclass(BrokenOptionalLibrary, ImportError)  # pytest.importorskip would skip an ImportError
