"""A group of barswarm copies stepped on shared arrays, in this process or in a worker process.

``BarSwarmVecEnv`` splits its M copies into groups: one ``CopyGroup`` in the
training process and, with ``n_workers > 0``, one per worker process behind a
``RemoteCopyGroup`` (same methods, over a pipe). Every group reads its slots'
actions from, and writes its slots' observations, rewards and contact counts
to, arrays that cover all M x N slots (``SlotArrays``: shared memory when
there are workers), so a step moves no observation through a pipe: the
training process raises each worker's step counter (``StepSignal``) and gets a
message back only for the copies whose episode ended.

Failed bars (``failure_step``, ``failure_rate``): ``SlotArrays.status`` says per slot whether
its bar is live, failed in this step (``FAILED_NOW``: the slot's episode ends, terminated) or
failed earlier (``PADDED``: its observation row is written as zeros); a copy whose bars have
all failed ends like one that reached the time limit (reported and reset at once).

The safety filter (``shield``: ``baselines.safety.ShieldSettings``, for ``--shield``) runs in the
group, where the step runs: each copy's proposed actions are filtered by its
``SafetyFilter`` from the observations that copy last returned (its rows of ``SlotArrays.obs``), all
bars at once, and the filtered ones are stepped; ``SlotArrays.shield_*`` hold what the filter did
per slot (the rewards stay the env's; ``BarSwarmVecEnv`` pays the penalty).

Seeds: copy m's episode e starts from ``reset(seed=base + m + e * M)``; the
base seed and each copy's episode counter live in the shared arrays too, so
the training process and the workers agree on them without messages.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import signal
import time
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np

from barswarm_env import barswarm_v0

#: ``SlotArrays.status`` values: the bar is live, failed in this step, or failed in an earlier step (padded).
LIVE, FAILED_NOW, PADDED = 0, 1, 2


@dataclass
class SlotArrays:
    """Per-slot arrays of M copies x N bars (slot ``m * N + k`` is bar_k of copy m), plus the seed stream."""

    actions: np.ndarray  # (M N, action size) float32, written by the training process
    obs: np.ndarray  # (M N, obs size) float32
    rewards: np.ndarray  # (M N,) float32
    new_contacts: np.ndarray  # (M N,) int64
    episode: np.ndarray  # (M,) int64: index of each copy's next episode
    base_seed: np.ndarray  # (1,) int64
    status: np.ndarray  # (M N,) int8: LIVE, FAILED_NOW or PADDED
    returns: np.ndarray  # (M N,) float64: each slot's return in the current episode
    lengths: np.ndarray  # (M,) int64: steps of each copy's current episode
    started: np.ndarray  # (M,) float64: time.perf_counter() at each copy's reset
    shield_change: np.ndarray  # (M N,) float64: |filtered - proposed| of the last step (0 without the filter)
    shield_intervened: np.ndarray  # (M N,) int8: 1 where the filter changed the last step's action
    shield_fallback: np.ndarray  # (M N,) int8: 1 where the filter stopped the bar (no feasible action)

    @classmethod
    def allocate(cls, n_copies: int, n_agents: int, obs_size: int, action_size: int, ctx=None) -> SlotArrays:
        """Plain arrays (``ctx=None``) or arrays in shared memory from a multiprocessing context."""
        slots = n_copies * n_agents
        shapes = {
            "actions": ((slots, action_size), np.float32, ctypes.c_float),
            "obs": ((slots, obs_size), np.float32, ctypes.c_float),
            "rewards": ((slots,), np.float32, ctypes.c_float),
            "new_contacts": ((slots,), np.int64, ctypes.c_int64),
            "episode": ((n_copies,), np.int64, ctypes.c_int64),
            "base_seed": ((1,), np.int64, ctypes.c_int64),
            "status": ((slots,), np.int8, ctypes.c_int8),
            "returns": ((slots,), np.float64, ctypes.c_double),
            "lengths": ((n_copies,), np.int64, ctypes.c_int64),
            "started": ((n_copies,), np.float64, ctypes.c_double),
            "shield_change": ((slots,), np.float64, ctypes.c_double),
            "shield_intervened": ((slots,), np.int8, ctypes.c_int8),
            "shield_fallback": ((slots,), np.int8, ctypes.c_int8),
        }
        arrays = {}
        for name, (shape, dtype, ctype) in shapes.items():
            if ctx is None:
                arrays[name] = np.zeros(shape, dtype=dtype)
            else:
                arrays[name] = ctx.RawArray(ctype, int(np.prod(shape)))
        return cls(**arrays) if ctx is None else cls._views(arrays, shapes)

    @classmethod
    def _views(cls, raw: dict, shapes: dict) -> SlotArrays:
        out = cls(**{name: np.frombuffer(raw[name], dtype=shapes[name][1]).reshape(shapes[name][0]) for name in raw})
        out.raw = (raw, shapes)  # what a worker process needs to map the same memory
        return out


@dataclass
class EndedEpisode:
    """A copy whose episode ended in this step (time limit, or every bar failed) and that was reset at once."""

    copy: int
    terminal_obs: np.ndarray  # (N, obs size): the last observation of the ended episode
    returns: np.ndarray  # (N,) each slot's episode return
    length: int
    seconds: float
    reset_infos: list[dict]  # per slot, from the new episode's reset
    status: np.ndarray  # (N,) int8: each slot's SlotArrays.status in the ending step


class CopyGroup:
    """Copies ``copies`` of the env (in this process), stepped on the shared ``SlotArrays``."""

    def __init__(
        self, copies: list[int], n_copies: int, arrays: SlotArrays, render_mode=None, shield=None, **env_kwargs
    ):
        self.copies = list(copies)
        self.n_copies = n_copies
        self.arrays = arrays
        self.envs = {m: barswarm_v0.parallel_env(render_mode=render_mode, **env_kwargs) for m in self.copies}
        self.filters = {}
        if shield is not None:  # ShieldSettings: each copy's SafetyFilter, built where the copy steps
            from baselines.safety import SafetyFilter

            self.filters = {m: SafetyFilter(env, shield) for m, env in self.envs.items()}
        self.n_agents = n = len(self.envs[self.copies[0]].possible_agents)
        first, last = self.copies[0], self.copies[-1]
        if self.copies != list(range(first, last + 1)):
            raise ValueError(f"copies={copies!r} is invalid: a group's copies must be consecutive")
        self._rows = slice(first * n, (last + 1) * n)  # the group's slots in the shared arrays
        self._slices = {m: slice(m * n, (m + 1) * n) for m in self.copies}
        self._copy_rows = slice(first, last + 1)
        self._failing = {m: env.unwrapped.failed_bars_possible for m, env in self.envs.items()}

    def _reset_copy(self, m: int, options: dict | None) -> list[dict]:
        arrays = self.arrays
        seed = int(arrays.base_seed[0]) + m + int(arrays.episode[m]) * self.n_copies
        env = self.envs[m]
        obs, infos = env.reset(seed=seed, options=options or None)
        arrays.episode[m] += 1
        arrays.obs[self._slices[m]] = np.stack([obs[a] for a in env.possible_agents])
        arrays.status[self._slices[m]] = LIVE
        arrays.returns[self._slices[m]] = 0.0
        arrays.lengths[m] = 0
        arrays.started[m] = time.perf_counter()
        return [dict(infos.get(a, {})) for a in env.possible_agents]

    def reset(self, options: dict[int, dict]) -> list[list[dict]]:
        """Reset every copy (``options[m]`` for copy m); per copy, its slots' reset infos."""
        return [self._reset_copy(m, options.get(m)) for m in self.copies]

    def step(self) -> list[EndedEpisode]:
        """Step every copy from the shared actions; reset (and report) the copies whose episode ended.

        A copy ends at the time limit or when all its bars have failed. Slots whose bar failed in
        an earlier step get a zero observation row (``PADDED``); see ``SlotArrays.status``.
        """
        arrays = self.arrays
        ended = []
        for m in self.copies:
            rows = self._slices[m]
            env = self.envs[m]
            actions = arrays.actions[rows]
            if self.filters:  # from the observations this copy last returned (a padded row constrains nobody)
                actions, done = self.filters[m](arrays.obs[rows], actions)
                arrays.shield_change[rows] = done.change
                arrays.shield_intervened[rows] = done.intervened
                arrays.shield_fallback[rows] = done.fallback
            obs, reward, new_contacts, truncated = env.step_array(actions)
            arrays.obs[rows] = obs
            arrays.rewards[rows] = reward
            arrays.new_contacts[rows] = new_contacts
            all_failed = False
            if self._failing[m]:
                failed = env.unwrapped.failed
                before = arrays.status[rows] != LIVE
                arrays.status[rows] = np.where(failed, np.where(before, PADDED, FAILED_NOW), LIVE)
                arrays.obs[rows][before] = 0.0
                all_failed = bool(failed.all())
            if truncated or all_failed:
                ended.append(m)
        arrays.returns[self._rows] += arrays.rewards[self._rows]  # the group's rows, in one operation
        arrays.lengths[self._copy_rows] += 1
        return [self._end_episode(m) for m in ended]

    def _end_episode(self, m: int) -> EndedEpisode:
        """Report and reset copy m, whose episode ended in this step (time limit, or every bar failed)."""
        rows, arrays = self._slices[m], self.arrays
        terminal, status = arrays.obs[rows].copy(), arrays.status[rows].copy()
        returns, length = arrays.returns[rows].copy(), int(arrays.lengths[m])
        seconds = round(time.perf_counter() - arrays.started[m], 6)
        return EndedEpisode(m, terminal, returns, length, seconds, self._reset_copy(m, None), status)

    # ---------------------------------------------- attributes of one copy
    def get_attr(self, m: int, name: str) -> Any:
        return getattr(self.envs[m], name)

    def set_attr(self, m: int, name: str, value: Any) -> None:
        setattr(self.envs[m], name, value)

    def env_method(self, m: int, name: str, args: tuple, kwargs: dict) -> Any:
        return getattr(self.envs[m], name)(*args, **kwargs)

    def render(self) -> list[np.ndarray]:
        return [self.envs[m].render() for m in self.copies]

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


#: After a step, a worker spins this long waiting for the next one before it sleeps on its pipe.
SPIN_SECONDS = 0.005
#: Slots of a worker's step signal (under its lock).
GO, DONE, ASLEEP, MESSAGE = range(4)


class StepSignal:
    """Step handshake between the training process and one worker, in shared memory.

    A pipe's round trip can cost more than stepping a 10-bar copy (``benchmarks/bench_parts.py``
    times both), so steps are signalled through shared counters instead: the
    training process raises ``GO``, the worker steps and sets ``DONE``. Both read
    and write the counters under one lock, which orders the memory accesses (the
    shared arrays are written before ``DONE`` on any CPU) and makes the sleep
    handshake race-free: a worker that has spun ``SPIN_SECONDS`` without a step
    sets ``ASLEEP`` and blocks on its pipe; the training process, seeing
    ``ASLEEP`` when it raises ``GO``, sends a wake-up. Spinning reads the
    counter without the lock (an aligned 8-byte read is atomic) and takes the
    lock only to confirm a change, so a spinning process writes no shared
    memory and stays light on the other core.
    """

    def __init__(self, ctx):
        self.lock = ctx.Lock()
        self.values = ctx.RawArray(ctypes.c_int64, 4)

    # ------------------------------------------------- training process side
    def post(self, step: int, conn) -> None:
        with self.lock:
            self.values[GO] = step
            asleep = self.values[ASLEEP]
        if asleep:
            conn.send("wake")

    def wait_done(self, step: int, process) -> bool:
        """Spin until the worker has finished ``step``; True if it also sent a message."""
        values = self.values
        deadline = time.perf_counter() + 0.05
        while True:
            if values[DONE] == step:
                with self.lock:  # orders the reads of the shared arrays after the worker's writes
                    return bool(values[MESSAGE])
            if time.perf_counter() > deadline:
                if not process.is_alive():
                    raise RuntimeError(f"the worker process {process.name} died (exit code {process.exitcode})")
                deadline = time.perf_counter() + 0.05

    # ----------------------------------------------------------- worker side
    def wait_go(self, last: int, conn) -> bool:
        """Spin (then sleep) until a step after ``last`` is posted (True) or a message arrives (False)."""
        values = self.values
        deadline = time.perf_counter() + SPIN_SECONDS
        spins = 0
        while True:
            if values[GO] > last:
                with self.lock:  # orders the reads of the actions after the training process's writes
                    return True
            spins += 1
            if spins % 32:
                continue
            if conn.poll():
                return False
            if time.perf_counter() > deadline:
                with self.lock:
                    if self.values[GO] > last:
                        return True
                    self.values[ASLEEP] = 1
                conn.poll(None)  # a wake-up or a method call
                with self.lock:
                    self.values[ASLEEP] = 0
                deadline = time.perf_counter() + SPIN_SECONDS

    def finish(self, step: int, message: bool) -> None:
        with self.lock:
            self.values[MESSAGE] = int(message)
            self.values[DONE] = step

    @property
    def go(self) -> int:
        with self.lock:
            return self.values[GO]


def _serve(conn, step_signal: StepSignal, copies, n_copies, raw, render_mode, shield, env_kwargs) -> None:
    """Worker process: build a CopyGroup on the shared memory ``raw``; step it on signal, serve calls.

    Ctrl-C reaches every process of the terminal's process group: the worker ignores it and
    lets the training process stop (and close it) in order.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    group = CopyGroup(copies, n_copies, SlotArrays._views(*raw), render_mode, shield, **env_kwargs)
    last = 0
    while True:
        if step_signal.wait_go(last, conn):
            last = step_signal.go
            try:
                ended = group.step()
                message = ("ok", ended) if ended else None
            except Exception as exc:  # reported to, and raised in, the training process
                message = ("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            if message is not None and not _reply(conn, message):
                break
            step_signal.finish(last, message is not None)
            continue
        try:
            request = conn.recv()
        except EOFError:  # the training process went away
            break
        if request == "wake":
            continue
        method, args = request
        try:
            reply = ("ok", getattr(group, method)(*args))
        except Exception as exc:
            reply = ("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        if not _reply(conn, reply) or method == "close":
            break
    conn.close()


def _reply(conn, message) -> bool:
    """Send ``message`` to the training process; False if it has already closed its end.

    On Ctrl-C the training process may close the pipe before it reads the reply to its last
    request; the worker then stops quietly instead of printing a BrokenPipeError traceback.
    """
    try:
        conn.send(message)
    except (BrokenPipeError, ConnectionResetError):
        return False
    return True


class RemoteCopyGroup:
    """A ``CopyGroup`` in a worker process: the same methods, called over a pipe.

    ``step`` is split in ``post_step`` and ``finish_step`` (through the ``StepSignal``) so the
    training process can step its own copies while the workers step theirs.
    """

    def __init__(self, copies, n_copies, arrays: SlotArrays, ctx, render_mode=None, shield=None, **env_kwargs):
        self.copies = list(copies)
        self._conn, child = ctx.Pipe()
        self._signal = StepSignal(ctx)
        self._step = 0
        args = (child, self._signal, self.copies, n_copies, arrays.raw, render_mode, shield, env_kwargs)
        self.process = ctx.Process(target=_serve, args=args, daemon=True, name=f"barswarm-copies-{self.copies[0]}")
        self.process.start()
        child.close()
        self._closed = False

    def post_step(self) -> None:
        self._step += 1
        try:  # a sleeping worker is woken over its pipe, which a dead worker has closed
            self._signal.post(self._step, self._conn)
        except (BrokenPipeError, ConnectionResetError):
            raise RuntimeError(
                f"the worker process {self.process.name} died (exit code {self.process.exitcode})"
            ) from None

    def finish_step(self) -> list[EndedEpisode]:
        if self._signal.wait_done(self._step, self.process):
            return self.receive()
        return []

    def send(self, method: str, *args) -> None:
        self._conn.send((method, args))

    def receive(self):
        try:
            status, value = self._conn.recv()
        except EOFError:
            raise RuntimeError(f"the worker process of copies {self.copies} died") from None
        if status == "error":
            raise RuntimeError(f"in the worker process of copies {self.copies}: {value}")
        return value

    def call(self, method: str, *args):
        self.send(method, *args)
        return self.receive()

    def __getattr__(self, method: str):
        if method.startswith("_") or method in ("copies", "process"):
            raise AttributeError(method)
        return lambda *args: self.call(method, *args)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self.process.is_alive():
                self.call("close")
        except (RuntimeError, OSError):
            pass
        self._conn.close()
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.terminate()


#: The training process's share of copies relative to a worker's: it also runs the policy and the
#: rollout buffer, which at N = 10 take about as long as its env steps (bench_adapter, 8 copies).
LOCAL_SHARE = 0.5


def split_copies(n_copies: int, n_workers: int) -> list[list[int]]:
    """Copies of the training process, then of each worker: contiguous, every process at least one."""
    local = round(n_copies * LOCAL_SHARE / (n_workers + LOCAL_SHARE)) if n_workers else n_copies
    local = max(1, min(n_copies - n_workers, local))
    rest = np.array_split(np.arange(local, n_copies), n_workers) if n_workers else []
    return [list(range(local))] + [[int(m) for m in part] for part in rest]


def worker_context(start_method: str | None = None):
    """SB3's choice: forkserver where available (safe with torch threads), else spawn."""
    if start_method is None:
        start_method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    return multiprocessing.get_context(start_method)
