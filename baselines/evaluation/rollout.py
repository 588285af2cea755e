"""Seeded episodes of named policies -> per-episode metric records (and their time series).

``evaluate(plan, seeds)`` runs, for every ``(config, entries)`` of the plan, every
entry on a fresh env of that config from each seed (``reset(seed=s)``, the same
seeds for every policy), with ``episode.run_episode``. Each finished
episode is an ``Episode``: its metric record (``metrics.episode_row``) and, unless
``keep_records=False``, the ``EpisodeRecord`` with its time series for the plots.

``log(episode)`` is called as each episode ends; if one fails, ``EpisodeError``
carries the episodes that finished before it, so a command can still write them.
With ``workers`` > 1 each entry's episodes run in a forked worker process
(``workers.in_order``): the same episodes in the same order, logged as each entry ends; a plan
whose envs would not fit in memory that many at once is refused first (``check_plan_fits``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

from barswarm_env import barswarm_v0
from barswarm_env.capacity import check_fits

from .episode import EpisodeRecord, run_episode
from .metrics import episode_row
from .workers import can_fork, check_workers, in_order

#: Frames of an animated episode: one every RENDER_EVERY steps.
RENDER_EVERY = 5


@dataclass
class Entry:
    """One evaluated policy: its table name and ``build(env, seed) -> policy``; ``run_dir`` for a trained model."""

    name: str
    build: Callable
    run_dir: object = None
    run_config: dict | None = None


def named_entry(name: str) -> Entry:
    """A policy of ``baselines.policies`` by name (``<name>+shield``: it wearing the safety filter)."""
    from baselines.policies import make_policy

    return Entry(name, lambda env, seed: make_policy(name, env, seed))


def shielded_entry(entry: Entry) -> Entry:
    """``entry`` wearing the safety filter (``baselines.safety.shielded``), named ``<name>+shield``."""
    from baselines.policies import SHIELD_SUFFIX
    from baselines.safety import shielded

    def build(env, seed):
        return shielded(entry.build(env, seed), env)

    return Entry(entry.name + SHIELD_SUFFIX, build, entry.run_dir, entry.run_config)


@dataclass
class Episode:
    """A finished episode: its metric record and (if kept) its ``EpisodeRecord``."""

    row: dict
    record: EpisodeRecord | None = None


class EpisodeError(RuntimeError):
    """An episode failed (``message`` says which and why); ``episodes`` holds those that finished before it."""

    def __init__(self, message: str, episodes: list[Episode]):
        super().__init__(message)
        self.episodes = episodes


def failure_message(policy: str, seed: int, cause: Exception) -> str:
    """The one line saying which episode failed and why."""
    return f"episode of policy {policy!r} from seed {seed} failed: {type(cause).__name__}: {cause}"


@dataclass
class EntryRun:
    """One entry's episodes on one config, as ``run_entry`` returns them; ``error``: the failure's message."""

    episodes: list[Episode]
    error: str | None = None


def run_entry(config, entry: Entry, seeds, render: bool, keep_records: bool, report: Callable | None = None):
    """``entry``'s episodes from every seed on one fresh env of ``config`` (``render``: frames of the first).

    ``report(episode)`` is called as each episode ends. Stops at the first failing episode (``EntryRun.error``).
    """
    env = barswarm_v0.parallel_env(config=config, render_mode="rgb_array" if render else None)
    done: list[Episode] = []
    try:
        for k, seed in enumerate(seeds):
            try:
                policy = entry.build(env, seed)
                record = run_episode(env, policy, seed, render_every=RENDER_EVERY if render and k == 0 else 0)
                episode = Episode(episode_row(record, env, entry.name, policy), record if keep_records else None)
            except Exception as exc:
                return EntryRun(done, failure_message(entry.name, seed, exc))
            done.append(episode)
            if report is not None:
                report(episode)
    finally:
        env.close()
    return EntryRun(done)


def envs_at_once(plan, workers: int) -> int:
    """How many envs ``evaluate(plan, workers=workers)`` runs at the same time: one per forked worker
    (at most one per entry), 1 when it runs serially (``workers`` 1, or no fork: ``workers.can_fork``)."""
    jobs = sum(len(group) for _, group in plan)
    forked = min(check_workers(workers), jobs)
    return forked if forked > 1 and can_fork() else 1


def check_plan_fits(plan, workers: int) -> None:
    """ValueError if the envs that ``evaluate(plan, workers=workers)`` runs at once may not fit this machine's
    memory (``capacity.check_fits`` of every config with ``envs_at_once``; each env checks itself alone)."""
    envs = envs_at_once(plan, workers)
    if envs == 1:
        return
    for config, group in plan:
        if group:
            try:
                check_fits(config, envs=envs)
            except ValueError as exc:
                raise ValueError(f"--workers {workers}: {exc} (--workers 1 runs one env at a time)") from None


def evaluate(
    plan,
    seeds,
    progress: bool = False,
    log: Callable | None = None,
    gif_policy: str | None = None,
    keep_records: bool = True,
    workers: int = 1,
) -> list[Episode]:
    """Episodes of every ``(config, entries)`` of ``plan`` from every seed, in plan, entry, seed order.

    ``gif_policy``: that entry's first episode keeps rendered frames (``record.frames``). ``log(episode)``
    is called as each episode ends. ``workers`` > 1: the entries run in that many forked processes
    (``workers.in_order``), each entry's episodes in one of them: the episodes are the serial run's, in
    the same order, and ``log`` sees each entry's episodes when the entry has ended.
    """
    seeds = [int(s) for s in seeds]
    entries = [(config, entry) for config, group in plan for entry in group]
    total = len(entries) * len(seeds)
    check_plan_fits(plan, workers)  # before any episode: the envs that run at once must fit together
    forked = envs_at_once(plan, workers) > 1
    bar = None if forked else _progress(total, progress)  # forked: the bar's thread starts after the fork
    done: list[Episode] = []

    def report(episode: Episode) -> None:
        done.append(episode)
        if log is not None:
            log(episode)
        if bar is not None:
            bar.set_postfix(n_bars=episode.row["n_bars"], policy=episode.row["policy"])
            bar.update()

    if forked:
        _load_kernels(plan[0][0], seeds[0])
    inline = None if forked else report  # serial: each episode reported as it ends
    jobs = [
        partial(run_entry, config, entry, seeds, entry.name == gif_policy, keep_records, inline)
        for config, entry in entries
    ]
    results = in_order(jobs, workers if forked else 1)
    try:
        for run in results:
            if forked:
                if bar is None:
                    bar = _progress(total, progress)
                for episode in run.episodes:
                    report(episode)
            if run.error is not None:
                raise EpisodeError(run.error, done)
    finally:
        results.close()
        if bar is not None:
            bar.close()
    return done


def _load_kernels(config, seed: int) -> None:
    """Reset an env of ``config`` here, before the workers fork, so that they inherit what that loads.

    numba sets up its compiler target and reads each compiled kernel from its on-disk cache once per
    process, at the first call (about as long as a few hundred steps at N = 10): done once here, it is
    not done again in every worker. Only a warm-up: if the reset fails, the episodes report it.
    """
    env = barswarm_v0.parallel_env(config=config)
    try:
        env.reset(seed=seed)
    except Exception:  # noqa: BLE001 - the same reset fails in the workers' episodes, which carry the error
        pass
    finally:
        env.close()


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="episodes", file=sys.stderr)


def by_policy(episodes) -> dict[str, list[Episode]]:
    """Episodes grouped by policy name, in first-seen order."""
    out: dict[str, list[Episode]] = {}
    for e in episodes:
        out.setdefault(e.row["policy"], []).append(e)
    return out
