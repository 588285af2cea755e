"""The Ray session of a training run, and SIGINT handling between iterations.

``RaySession``: ``ray.init`` (local, or ``--address``) unless Ray is already initialised;
shuts down only what it started. ``StopRequest``: the first Ctrl-C stops after the running
iteration, a second aborts.
"""

from __future__ import annotations

import os
import sys

from .args import PROG, RLlibTrainError


def probe_address(address: str, timeout: float = 5.0) -> None:
    """For ``HOST:PORT``, fail in one line unless something listens there (``ray.init`` would wait for minutes)."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", "local" or a ray:// client address: Ray resolves and reports those itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise RLlibTrainError(
            f"no Ray cluster at {address} ({exc.strerror or exc}): start one with 'ray start --head' "
            "or pass --address auto on a node of the cluster"
        ) from None


class RaySession:
    """``ray.init`` (local or ``address``) unless Ray is already initialised; shuts down only what it started."""

    def __init__(self, address: str | None, num_cpus: int | None):
        self.address, self.num_cpus, self.started = address, num_cpus, False

    def __enter__(self):
        import ray

        if ray.is_initialized():
            return self
        if self.address:
            probe_address(self.address)
        # workers of a cluster do not inherit the driver's environment: hand them its hash seed
        hashseed = os.environ.get("PYTHONHASHSEED")
        runtime_env = {"env_vars": {"PYTHONHASHSEED": hashseed}} if hashseed is not None else None
        try:
            if self.address:
                ray.init(address=self.address, runtime_env=runtime_env)
            else:
                ray.init(num_cpus=self.num_cpus or os.cpu_count(), include_dashboard=False, runtime_env=runtime_env)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {self.address!r}" if self.address else "a local Ray"
            raise RLlibTrainError(f"could not start or join {where}: {str(exc).splitlines()[0]}") from None
        self.started = True
        return self

    def __exit__(self, *exc):
        import ray

        if self.started:
            ray.shutdown()


class StopRequest:
    """SIGINT handling during training: the first Ctrl-C stops after the running iteration, a second aborts.

    Stopping at an iteration boundary leaves a consistent checkpoint (the learner and the env
    runners are between updates); an iteration takes seconds.
    """

    def __init__(self):
        self.requested = False
        self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"{PROG}: stopping after this iteration (Ctrl-C again to abort)", file=sys.stderr, flush=True)

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
