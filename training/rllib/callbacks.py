"""The RLlib callback of the trainer: per-episode seeds and the swarm metrics of every training episode.

``SwarmMetricsCallback`` is a plain subclass of RLlib's ``RLlibCallback``; this module imports
Ray, so only code that builds an algorithm imports it (``training.rllib.algorithm``). Ray
pickles the class by reference and finds it here again in the env runners.
"""

from __future__ import annotations

import math

from ..core.shield import rollout_stats

try:
    from ray.rllib.callbacks.callbacks import RLlibCallback
except ImportError:  # Ray 2.40
    from ray.rllib.algorithms.callbacks import DefaultCallbacks as RLlibCallback


def parallel_env(env, env_index: int = 0):
    """The PettingZoo parallel env inside what RLlib hands to callbacks (vector env, wrapper, or the env)."""
    envs = getattr(env, "envs", None)
    inner = envs[env_index] if envs is not None else env
    inner = getattr(inner, "unwrapped", inner)
    return getattr(inner, "par_env", inner)  # ParallelPettingZooEnv


def barswarm_base(env, env_index: int = 0):
    """The ``BarSwarmParallelEnv`` inside what RLlib hands to callbacks (vector env, wrapper, or the env)."""
    return parallel_env(env, env_index).unwrapped


def episode_shield_stats(env, env_index: int = 0) -> dict[str, float]:
    """The safety filter's intervention rate and mean change in the episode (``ShieldedEnv``; {} without it)."""
    counts = getattr(parallel_env(env, env_index), "episode_counts", None)
    return {} if counts is None else rollout_stats(*counts)


def episode_swarm_metrics(base, j0: float) -> dict[str, float]:
    """The swarm metrics of a finished episode, as in ``baselines.evaluation.episode`` (from ``swarm_metrics()``)."""
    m = base.swarm_metrics()
    return {
        "j_reduction": float(1.0 - m["lyapunov"] / j0),
        "final_diameter": float(m["diameter"]),
        "collisions": float(m["collisions"]),
        "steps_in_contact": float(m["steps_in_contact"]),
        "final_polar_order": float(m["polar_order"]),
        # J_0 - J_end: what the potential reward of all bars adds up to, before collision penalties
        "lyapunov_drop": float(j0 - m["lyapunov"]),
    }


class SwarmMetricsCallback(RLlibCallback):
    """Logs the swarm metrics of every finished training episode to RLlib's ``env_runners/swarm/*``.

    ``on_episode_start`` remembers J after the reset; ``on_episode_end`` (called before the
    vector env's next-step auto-reset, so the env still holds the final state) reads
    ``swarm_metrics()`` of the underlying parallel env. Averaged over the same episodes
    as RLlib's ``episode_return_mean``. With ``--shield`` it also logs each episode's
    intervention rate and mean change (``env_runners/shield/*``, ``training.core.shield.STAT_NAMES``).
    """

    def on_environment_created(self, *, env_runner=None, env=None, **kwargs) -> None:
        from .env import assign_seeds

        if env_runner is not None and env is not None:
            assign_seeds(env_runner, env)  # every episode of every sub-env on its own seed (training.core.seeds)
        # Seed the runner's random, numpy and torch again once its env exists: with Ray 2.40 the
        # exploration noise of two runs of the same seed differed without this (tested).
        seed = getattr(getattr(env_runner, "config", None), "seed", None)
        if seed is not None:
            import random

            import numpy as np
            import torch

            seed = int(seed + (getattr(env_runner, "worker_index", 0) or 0))
            random.seed(seed)
            np.random.seed(seed)
            torch.manual_seed(seed)

    def on_episode_start(self, *, episode, env=None, env_index=0, **kwargs) -> None:
        # one callback object per env runner, one ongoing episode per sub-env
        # (kept here rather than in episode.custom_data, which Ray 2.40 lacks)
        if not hasattr(self, "_j0"):
            self._j0 = {}
        self._j0[env_index] = float(barswarm_base(env, env_index).swarm_metrics()["lyapunov"])

    def on_episode_end(self, *, episode, env=None, env_index=0, metrics_logger=None, env_runner=None, **kwargs):
        j0 = getattr(self, "_j0", {}).pop(env_index, None)
        if j0 is None or metrics_logger is None:
            return
        cfg = getattr(env_runner, "config", None)
        window = getattr(cfg, "metrics_num_episodes_for_smoothing", 100)
        window = max(1, math.ceil(window / max(1, getattr(cfg, "num_env_runners", 1) or 1)))
        for key, value in episode_swarm_metrics(barswarm_base(env, env_index), j0).items():
            metrics_logger.log_value(("swarm", key), value, reduce="mean", window=window)
        for key, value in episode_shield_stats(env, env_index).items():  # --shield: the filter's interventions
            metrics_logger.log_value(("shield", key), value, reduce="mean", window=window)
