"""SIGINT held back while a run's files are written, so that Ctrl-C never leaves half a checkpoint."""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def sigint_deferred():
    """Hold Ctrl-C (SIGINT) back while a checkpoint is written, and raise it right after.

    A ``KeyboardInterrupt`` raised inside torch's zip writer does not reach the trainer as one:
    the writer's clean-up raises a ``RuntimeError`` in its place, so the run ends as a crash,
    not as an interrupt that ``--resume`` continues, and the file is left broken. Inside the
    block a SIGINT is only noted; once the files are complete the previous handler gets it
    (Python's default raises ``KeyboardInterrupt`` there). Outside the main thread, where Python
    runs no signal handler, and when SIGINT is ignored (a process started with it ignored, as
    ``nohup`` and background jobs of a non-interactive shell are), the block does nothing.
    """
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) in (
        signal.SIG_IGN,
        None,
    ):
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        if callable(previous):
            previous(signal.SIGINT, None)
        elif previous == signal.SIG_DFL:
            raise KeyboardInterrupt
