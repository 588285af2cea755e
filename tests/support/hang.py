"""How long a test waits for a subprocess, a worker or an event before calling it hung.

Only a guard against hangs, never a speed check: generous enough for a loaded machine
(the suite must pass with a CPU hog on both cores; importing torch and Ray alone can then
take minutes).
"""

HANG_TIMEOUT = 900  # seconds


def run_module(module: str, *args: str, **kwargs):
    """``python -m module args...`` in a subprocess, output captured as text, under the hang guard."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=HANG_TIMEOUT, **kwargs
    )
