"""Run independent jobs of the evaluation (one policy's episodes, one figure) in forked worker processes.

``in_order(jobs, workers)`` calls each zero-argument ``job`` and yields the results in the jobs'
order, however the workers interleave them. With ``workers > 1`` and more than one job (on a
system that can fork, torch not loaded: ``can_fork``) the jobs run in a pool of forked processes:
they inherit the parent's state (the built plan, the compiled kernels, the imported modules), so a
job may be any closure, and only its result travels back (pickled). The jobs must not depend on one
another: each evaluation job builds its own env and policy from its own seeds, so a job's result is
the one the serial run gives, bit for bit (``tests/baselines/evaluation/test_workers.py``).
"""

from __future__ import annotations

import multiprocessing as mp
import sys
from collections.abc import Callable, Iterator

#: The jobs of the pool being run, read by the forked workers (set before the fork, never pickled).
_JOBS: list[Callable] = []


def check_workers(workers) -> int:
    """``workers`` as an int >= 1, else a ValueError / TypeError naming it."""
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise TypeError(f"workers={workers!r} is invalid: must be an int >= 1")
    if workers < 1:
        raise ValueError(f"--workers={workers} is invalid: must be >= 1")
    return workers


def can_fork() -> bool:
    """Whether worker processes can be forked here: the system forks (not Windows), and torch is not loaded.

    torch's OpenMP thread pool does not survive a fork: a forked worker can hang in its first parallel
    operation (an evaluation of the shipped policies with two workers did), so with torch imported
    (a trained policy among the evaluated ones) the jobs run in this process.
    """
    return "fork" in mp.get_all_start_methods() and "torch" not in sys.modules


def _call(index: int):
    return _JOBS[index]()


def in_order(jobs: list[Callable], workers: int = 1) -> Iterator:
    """Each job's result, in the jobs' order; ``workers`` > 1: the jobs in that many forked processes."""
    global _JOBS
    workers = min(check_workers(workers), len(jobs))
    if workers <= 1 or not can_fork():
        for job in jobs:
            yield job()
        return
    _JOBS = list(jobs)
    try:
        with mp.get_context("fork").Pool(workers) as pool:  # leaving the block ends the workers, even on an error
            yield from pool.imap(_call, range(len(jobs)))
    finally:
        _JOBS = []
