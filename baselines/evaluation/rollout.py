"""Seeded episodes of named policies -> per-episode metric records (and their time series).

``evaluate(plan, seeds)`` runs, for every ``(config, entries)`` of the plan, every
entry on a fresh env of that config from each seed (``reset(seed=s)``, the same
seeds for every policy), with ``episode.run_episode``. Each finished
episode is an ``Episode``: its metric record (``metrics.episode_row``) and, unless
``keep_records=False``, the ``EpisodeRecord`` with its time series for the plots.

``log(episode)`` is called as each episode ends; if one fails, ``EpisodeError``
carries the episodes that finished before it, so a command can still write them.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

from barswarm_env import barswarm_v0

from .episode import EpisodeRecord, run_episode
from .metrics import episode_row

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
    """An episode failed; ``episodes`` holds those that finished before it."""

    def __init__(self, policy: str, seed: int, cause: Exception, episodes: list[Episode]):
        super().__init__(f"episode of policy {policy!r} from seed {seed} failed: {type(cause).__name__}: {cause}")
        self.episodes = episodes


def evaluate(
    plan,
    seeds,
    progress: bool = False,
    log: Callable | None = None,
    gif_policy: str | None = None,
    keep_records: bool = True,
) -> list[Episode]:
    """Episodes of every ``(config, entries)`` of ``plan`` from every seed, in plan, entry, seed order.

    ``gif_policy``: that entry's first episode keeps rendered frames (``record.frames``).
    """
    seeds = [int(s) for s in seeds]
    total = sum(len(entries) for _, entries in plan) * len(seeds)
    bar = _progress(total, progress)
    done: list[Episode] = []
    for config, entries in plan:
        for entry in entries:
            render = entry.name == gif_policy
            env = barswarm_v0.parallel_env(config=config, render_mode="rgb_array" if render else None)
            for k, seed in enumerate(seeds):
                if bar is not None:
                    bar.set_postfix(n_bars=config.n_bars, policy=entry.name)
                try:
                    policy = entry.build(env, seed)
                    record = run_episode(env, policy, seed, render_every=RENDER_EVERY if render and k == 0 else 0)
                    episode = Episode(episode_row(record, env, entry.name, policy), record if keep_records else None)
                except Exception as exc:
                    env.close()
                    if bar is not None:
                        bar.close()
                    raise EpisodeError(entry.name, seed, exc, done) from exc
                done.append(episode)
                if log is not None:
                    log(episode)
                if bar is not None:
                    bar.update()
            env.close()
    if bar is not None:
        bar.close()
    return done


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
