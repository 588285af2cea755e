"""Shared test setup: make the package importable, keep pygame off-screen, keep SB3's logs out of the
system temp folder, start interruptible children.

A test module whose import fails (an optional library that is installed but broken, see
``tests/support/optional.py``) is collected as one failing test instead of an error that would
interrupt the collection of the whole suite: every other module still runs.
"""

import os
import pathlib
import signal
import subprocess
import sys

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tests.support.optional import BrokenOptionalLibrary  # noqa: E402


class ImportFailed(pytest.Item):
    """Stands for a test module that could not be imported: fails with the reason, names the library."""

    def __init__(self, *, message: str, **kwargs):
        super().__init__(**kwargs)
        self.message = message

    def runtest(self) -> None:
        pytest.fail(self.message, pytrace=False)

    def reportinfo(self):
        return self.path, None, f"{self.path.name}::{self.name}"


class GuardedModule(pytest.Module):
    """A test module whose import failure becomes a failing item (``ImportFailed``), not a collection error."""

    def collect(self):
        try:
            self.obj  # noqa: B018 - imports the module
        except BrokenOptionalLibrary as exc:
            return [ImportFailed.from_parent(self, name=f"import {exc.library}", message=str(exc))]
        except Exception as exc:  # a module-level import error of any other kind: still one failure, not a halt
            message = f"importing {self.path.name} failed: {type(exc).__name__}: {exc}"
            return [ImportFailed.from_parent(self, name="import", message=message)]
        return super().collect()


def pytest_pycollect_makemodule(module_path, parent):
    """Collect every test module through ``GuardedModule``."""
    if module_path.name != "__init__.py":
        return GuardedModule.from_parent(parent, path=module_path)
    return None


@pytest.fixture(autouse=True, scope="session")
def _sb3_log_folder(tmp_path_factory):
    """Point SB3's default log folder (``SB3_LOGDIR``) into pytest's temp tree for the whole session.

    Without it every ``learn`` call without a log folder leaves an empty ``SB3-<date>`` folder in the system
    temp folder. Children started by a test inherit the variable.
    """
    folder = tmp_path_factory.mktemp("sb3-logs")
    previous = os.environ.get("SB3_LOGDIR")
    os.environ["SB3_LOGDIR"] = str(folder)
    yield folder
    if previous is None:
        os.environ.pop("SB3_LOGDIR", None)
    else:
        os.environ["SB3_LOGDIR"] = previous


def _default_sigint() -> None:
    """In a child process: handle SIGINT again (a shell's background job starts children with it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def interruptible():
    """``start(cmd)``: a child that Ctrl-C can interrupt, in its own process group; killed at teardown."""
    procs = []

    def start(cmd):
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            preexec_fn=_default_sigint,
        )
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
