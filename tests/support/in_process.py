"""A command's ``main(argv)`` run in the test's own process, its result shaped as ``subprocess.run``'s.

For the checks of the command-line tools (``training.train``'s arguments, ``training.compare``'s damaged model
files) that fail before anything is trained or written: starting a child process that imports torch and SB3 again
(seconds per case) buys nothing there.
The real entry point (``python -m``, exit status, no traceback on stderr) keeps its own subprocess tests
(tests/baselines/evaluation/test_cli_errors.py and ``tests.support.hang.run_module``).
"""

from __future__ import annotations

import subprocess


def run_main(main, *args, capsys) -> subprocess.CompletedProcess:
    """``main([args...])`` with pytest's ``capsys``: its return value (or argparse's exit code) and output."""
    capsys.readouterr()  # what the test printed before is not the command's
    argv = [str(a) for a in args]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors exit with 2
        code = exc.code
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, out, err)


def run_train(*args, capsys) -> subprocess.CompletedProcess:
    """``python -m training.train args...``, in this process (see the module)."""
    from training.sb3.train import main

    return run_main(main, *args, capsys=capsys)
