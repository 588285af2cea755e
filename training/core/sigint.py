"""SIGINT during a training run: held back while a run's files are written (``sigint_deferred``), so that
Ctrl-C never leaves half a checkpoint, and noted while the run trains (``SigintRequest``), so that it is
acted on at a step of the trainer's choosing and never lost."""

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


class SigintRequest:
    """``with SigintRequest() as request:`` notes the first SIGINT (``request.requested``); a second raises at once.

    Python raises ``KeyboardInterrupt`` wherever the main thread is when the signal's handler runs,
    and there it can be lost: raised inside a finaliser (a ``__del__``, a weakref callback), it is
    printed as "Exception ignored" and the run trains on. So while a run trains the handler only
    notes the signal, and the trainer calls ``raise_if_requested`` at a point of its own (each
    environment step: ``training.sb3.callbacks.StopOnSigint``), which raises ``KeyboardInterrupt``
    there. A ``sigint_deferred`` block inside passes its held-back signal to this handler. Outside
    the main thread, and when SIGINT is ignored, the block does nothing (as ``sigint_deferred``).
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous = None
        self._active = False

    def _handle(self, signum, frame) -> None:
        if self.requested:  # the second Ctrl-C: abort now
            raise KeyboardInterrupt
        self.requested = True

    def raise_if_requested(self) -> None:
        """Raise ``KeyboardInterrupt`` here if a SIGINT was noted."""
        if self.requested:
            raise KeyboardInterrupt

    def __enter__(self) -> SigintRequest:
        self._active = threading.current_thread() is threading.main_thread() and signal.getsignal(
            signal.SIGINT
        ) not in (signal.SIG_IGN, None)
        if self._active:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> bool:
        if self._active:
            signal.signal(signal.SIGINT, self._previous)
        return False
