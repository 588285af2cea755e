"""Parameter sharing for Stable-Baselines3: M copies of the swarm as one VecEnv of M x N slots.

``BarSwarmVecEnv(n_envs=M, seed=s, **env_kwargs)`` holds M ``barswarm_v0``
parallel envs of N bars each. Slot ``m * N + k`` is agent ``bar_k`` of copy
``m``; one SB3 policy acts for every slot, so every bar shares one network.

SB3 conventions:

* ``step`` returns observations ``(M * N, obs_size)`` float32, rewards
  ``(M * N,)`` float32, dones ``(M * N,)`` bool and one info dict per slot
  (holding the env's per-agent info, e.g. ``new_contacts``).
* The env truncates every agent of a copy together after ``max_cycles`` steps:
  then the copy's N slots are done, each info has ``terminal_observation`` and
  ``TimeLimit.truncated = True`` (so PPO/SAC bootstrap the value, it is a time
  limit, not a terminal state), and ``episode = {"r", "l", "t"}`` (the slot's
  return and length, as SB3's ``Monitor`` would write, so ``ep_rew_mean`` is
  logged without a ``VecMonitor``), and the copy is reset at once.
* Failed bars (``failure_step``, ``failure_rate``): a bar's slot ends its episode in the step
  its bar fails, as a terminal state: ``dones[i] = True``, ``terminal_observation`` (that step's
  observation), ``episode`` (its return and length so far) and no ``TimeLimit.truncated`` (SB3
  does not bootstrap its value). Until its copy resets, the slot is padded: observation zeros,
  reward 0, done False (its action is ignored); when the copy resets (every bar failed, or
  the time limit), a padded slot is done again, terminal, with ``terminal_observation`` zeros
  and no ``episode`` info, so the padding never bootstraps into the next episode. A bar that
  fails in the time limit's step is reported terminated, not truncated.
* Seeding: episode ``e`` of copy ``m`` starts from ``reset(seed=seed + m + e * M)``
  (``e`` counts from ``first_episode``), so a run's training seeds are the
  contiguous range ``seed ... seed + M * episodes - 1`` (``seeds_used``).
  ``seed(s)`` restarts that stream at the next ``reset()``.

The hot path calls each copy's ``step_array`` (the env's ``step`` without
per-agent dicts) on its rows of one action array and writes its rows of one
observation array; the only per-slot Python work is the info dicts SB3's VecEnv
contract requires. ``n_workers > 0`` spreads the copies over worker processes
that step on shared memory (``copy_group``).

The safety filter in the loop (``shield=ShieldTraining(...)``, ``training.core.shield``; ``--shield``):
each copy's actions are filtered where that copy steps (``copy_group``, in the training process or
in a worker), from the observations it last returned; the physics runs the filtered action, while
SB3 keeps the policy's own. Every slot's info then has ``shield_intervened``, ``shield_change`` and
``shield_fallback`` of the step, its reward is the env's minus ``penalty * shield_change`` (or
``penalty * shield_intervened`` with ``penalty_kind="count"``; the
``episode`` infos keep the env's own return, as with ``ActionCost``), and ``shield_counts`` adds
up agent-steps, interventions and changes until ``pop_shield_stats`` reads them (per rollout).

``ActionCost`` optionally subtracts a small ``cost * ||action||^2`` per slot (a
training-side reward term). ``make_supersuit_vec_env`` builds the same slots through SuperSuit
(``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``), PettingZoo's
tutorial route, as an alternative.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from barswarm_env import barswarm_v0

from ..core.shield import ShieldTraining, rollout_stats
from .copy_group import (
    FAILED_NOW,
    LIVE,
    PADDED,
    CopyGroup,
    RemoteCopyGroup,
    SlotArrays,
    split_copies,
    worker_context,
)


class BarSwarmVecEnv(VecEnv):
    """M barswarm copies x N bars as one SB3 ``VecEnv`` of ``M * N`` parameter-shared slots.

    ``n_workers`` > 0 steps the copies in that many worker processes as well as in this
    one, on shared memory (``copy_group``); results are identical to ``n_workers=0``.
    ``start_method`` is the multiprocessing start method for them (default: forkserver
    where available, else spawn, as SB3's ``SubprocVecEnv``).
    """

    def __init__(
        self,
        n_envs: int = 1,
        seed: int | None = 0,
        render_mode: str | None = None,
        n_workers: int = 0,
        start_method: str | None = None,
        shield: ShieldTraining | None = None,
        **env_kwargs,
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs={n_envs!r} is invalid: must be an int >= 1")
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or not 0 <= n_workers < n_envs:
            raise ValueError(
                f"n_workers={n_workers!r} is invalid: must be an int from 0 to n_envs - 1 = {n_envs - 1} "
                "(every process steps at least one copy)"
            )
        if shield is not None and not isinstance(shield, ShieldTraining):
            raise TypeError(f"shield={shield!r} is invalid: must be a training.core.shield.ShieldTraining or None")
        self.shield = shield
        self.shield_counts = np.zeros(3)  # agent-steps, interventions, sum of changes (since pop_shield_stats)
        base = barswarm_v0.parallel_env(**env_kwargs).unwrapped  # validates env_kwargs here, not in a worker
        self.config = base.config
        self.obs_layout = base.obs_layout
        self.agents = list(base.possible_agents)
        self.n_copies = n_envs
        self.n_agents = n = len(self.agents)
        self.n_workers = n_workers
        obs_space, act_space = base.observation_space(self.agents[0]), base.action_space(self.agents[0])
        ctx = worker_context(start_method) if n_workers else None
        self._arrays = SlotArrays.allocate(n_envs, n, obs_space.shape[0], act_space.shape[0], ctx)
        self._actions_set = False
        kwargs = {"render_mode": render_mode, "shield": None if shield is None else shield.settings, **env_kwargs}
        parts = split_copies(n_envs, n_workers)
        self._local = CopyGroup(parts[0], n_envs, self._arrays, **kwargs)
        self._remotes = [RemoteCopyGroup(part, n_envs, self._arrays, ctx, **kwargs) for part in parts[1:]]
        self._group_of = {m: g for g in (self._local, *self._remotes) for m in g.copies}
        self._closed = False
        self._needs_reset = True
        super().__init__(n_envs * n, obs_space, act_space)  # reads render_mode through get_attr
        self.seed(seed)

    @property
    def envs(self) -> list:
        """The copies in this process (all of them when ``n_workers=0``)."""
        return [self._local.envs[m] for m in self._local.copies]

    # ----------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None, first_episode: int = 0) -> list[int]:
        """Restart the seed stream at the next ``reset()``: copy m's episode e uses ``seed + m + e * M``."""
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))
        self.base_seed = int(seed)
        self.first_episode = int(first_episode)
        self._arrays.base_seed[0] = self.base_seed
        self._arrays.episode[:] = first_episode
        self._needs_reset = True
        return [self.base_seed + m + first_episode * self.n_copies for m in range(self.n_copies)]

    @property
    def seeds_used(self) -> tuple[int, int] | None:
        """(first, last) seed of the episodes started since ``seed()``; None before the first reset."""
        last_episode = int(self._arrays.episode.max())
        if last_episode - self.first_episode <= 0:
            return None
        first = self.base_seed + self.first_episode * self.n_copies
        return first, self.base_seed + last_episode * self.n_copies - 1

    # -------------------------------------------------------------------- API
    def reset(self) -> np.ndarray:
        options = {m: self._options[m * self.n_agents] for m in range(self.n_copies)}  # a copy's first slot
        for remote in self._remotes:
            remote.send("reset", {m: options[m] for m in remote.copies})
        per_copy = self._local.reset(options)
        for remote in self._remotes:
            per_copy += remote.receive()
        self.reset_infos = [info for infos in per_copy for info in infos]
        self._needs_reset = False
        self._reset_options()
        return self._arrays.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, *self.action_space.shape):
            raise ValueError(
                f"actions have shape {actions.shape}: expected ({self.num_envs}, {self.action_space.shape[0]}) "
                f"= (n_envs * n_bars, action size)"
            )
        finite = np.isfinite(actions).all(axis=1)
        if not finite.all():  # checked for every slot before any copy moves
            slot = int(np.flatnonzero(~finite)[0])
            m, k = divmod(slot, self.n_agents)
            raise ValueError(
                f"action of slot {slot} (copy {m}, {self.agents[k]}) is not finite: {actions[slot].tolist()} "
                "(NaN and inf are rejected)"
            )
        self._arrays.actions[:] = actions
        self._actions_set = True

    def step_wait(self):
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first")
        if not self._actions_set:
            raise RuntimeError("step_wait() called without step_async()")
        self._actions_set = False
        for remote in self._remotes:
            remote.post_step()
        ended = self._local.step()
        for remote in self._remotes:
            ended += remote.finish_step()
        arrays, n = self._arrays, self.n_agents
        obs = arrays.obs.copy()
        infos = [{"new_contacts": c} for c in arrays.new_contacts.tolist()]
        rewards = arrays.rewards.copy()
        if self.shield is not None:
            rewards = self._shield_step(infos, rewards)
        dones = np.zeros(self.num_envs, dtype=bool)
        for slot in np.flatnonzero(arrays.status == FAILED_NOW).tolist():  # its bar failed: terminated
            m = slot // n
            dones[slot] = True
            infos[slot]["terminal_observation"] = obs[slot].copy()
            seconds = round(time.perf_counter() - float(arrays.started[m]), 6)
            infos[slot]["episode"] = {"r": float(arrays.returns[slot]), "l": int(arrays.lengths[m]), "t": seconds}
            obs[slot] = 0.0  # padded from now on, until its copy resets
        for end in ended:
            rows = slice(end.copy * n, (end.copy + 1) * n)
            dones[rows] = True
            for k, info in enumerate(infos[rows]):
                info["terminal_observation"] = end.terminal_obs[k]
                if end.status[k] == LIVE:  # the time limit
                    info["TimeLimit.truncated"] = True
                if end.status[k] != PADDED:  # a padded slot's episode was reported when its bar failed
                    info["episode"] = {"r": float(end.returns[k]), "l": end.length, "t": end.seconds}
                info.update(end.reset_infos[k])
        return obs, rewards, dones, infos

    def _shield_step(self, infos: list[dict], rewards: np.ndarray) -> np.ndarray:
        """The filter's per-slot infos and counts of this step; the rewards minus the intervention penalty."""
        arrays = self._arrays
        live = arrays.status != PADDED  # a padded slot's bar failed in an earlier step: no agent-step
        change, intervened = arrays.shield_change, arrays.shield_intervened.astype(bool)
        self.shield_counts += (np.count_nonzero(live), np.count_nonzero(intervened & live), change[live].sum())
        columns = zip(intervened.tolist(), change.tolist(), arrays.shield_fallback.astype(bool).tolist())
        for info, (hit, size, fallback) in zip(infos, columns):
            info.update(shield_intervened=hit, shield_change=size, shield_fallback=fallback)
        if self.shield.penalty:
            paid = self.shield.paid(change, intervened)
            rewards = (rewards - self.shield.penalty * np.where(live, paid, 0.0)).astype(np.float32)
        return rewards

    def pop_shield_stats(self) -> dict[str, float]:
        """``training.core.shield.STAT_NAMES`` since the last call (NaN without a step), and restart the counts."""
        stats = rollout_stats(*self.shield_counts)
        self.shield_counts[:] = 0.0
        return stats

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._local.close()
        for remote in self._remotes:
            remote.close()

    # ------------------------------------------------- attributes and methods
    def _copies(self, indices) -> list[int]:
        """Copy index of each requested slot."""
        return [int(i) // self.n_agents for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """Attribute of the copy that owns each slot (one value per slot)."""
        values = {}
        for m in self._copies(indices):
            if m not in values:
                values[m] = self._group_of[m].get_attr(m, attr_name)
        return [values[m] for m in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set the attribute once on every copy that owns one of the slots."""
        for m in sorted(set(self._copies(indices))):
            self._group_of[m].set_attr(m, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call the method once per copy owning one of the slots; its result is repeated for each slot."""
        results = {}
        for m in self._copies(indices):
            if m not in results:
                results[m] = self._group_of[m].env_method(m, method_name, method_args, method_kwargs)
        return [results[m] for m in self._copies(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """The copies are raw PettingZoo ParallelEnvs: never wrapped in a gymnasium wrapper."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> list[np.ndarray]:
        """One frame per copy (not per slot), with ``render_mode="rgb_array"``."""
        frames = self._local.render()
        for remote in self._remotes:
            frames += remote.render()
        return frames


class ActionCost(VecEnvWrapper):
    """Training-side reward term: subtract ``cost * ||action||^2`` (action clipped to [-1, 1]) from every slot.

    barswarm's potential reward is blind to global rotation and to small motions at rest, so a
    learned policy may drift or jitter there; a small action cost makes resting still pay. The
    ``episode`` infos (``ep_rew_mean``) keep reporting the env's own reward.
    """

    def __init__(self, venv: VecEnv, cost: float):
        super().__init__(venv)
        self.cost = float(cost)
        self._penalty = np.zeros(venv.num_envs, dtype=np.float32)

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        clipped = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        self._penalty = self.cost * np.square(clipped).sum(axis=1)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, (rewards - self._penalty).astype(np.float32), dones, infos


class _SuperSuitFixes(VecEnvWrapper):
    """What SuperSuit 3.x's SB3 wrapper lacks with SB3 >= 2 and gymnasium >= 1.

    ``seed()`` (SB3 calls it when a model gets a seed) reaches gymnasium's VectorEnv, which
    has none: keep the seed for the next ``reset()`` instead. ``get_attr("render_mode")`` fails
    the same way (SB3 then warns). Done slots lack
    ``TimeLimit.truncated``: barswarm only ever truncates, so every done slot gets it.
    """

    def __init__(self, venv):
        super().__init__(venv)
        self._pending_seed: int | None = None

    def get_attr(self, attr_name: str, indices=None) -> list:
        if attr_name == "render_mode":  # gymnasium's VectorEnv has no get_attr for it
            return [self.venv.render_mode for _ in self._get_indices(indices)]
        return self.venv.get_attr(attr_name, indices)

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._pending_seed = seed
        return [None if seed is None else seed + k for k in range(self.num_envs)]

    def reset(self):
        if self._pending_seed is None:
            return self.venv.reset()
        # SB3VecEnvWrapper.reset(seed) would call seed() again; reset SuperSuit's ConcatVecEnv directly
        obs, self.venv.reset_infos = self.venv.venv.reset(seed=self._pending_seed)
        self._pending_seed = None
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for done, info in zip(dones, infos):
            if done:
                info.setdefault("TimeLimit.truncated", True)
        return obs, rewards, dones, infos


def make_supersuit_vec_env(n_envs: int = 1, seed: int | None = 0, num_cpus: int = 0, **env_kwargs) -> VecEnv:
    """The same M x N slots through SuperSuit (PettingZoo's SB3 tutorial route), with ``VecMonitor``.

    ``num_cpus`` is SuperSuit's: 0 steps every copy in this process, k > 0 spreads them over k
    worker processes. Seeds: copy m's first episode uses ``seed + m`` (SuperSuit's ConcatVecEnv
    rule); later episodes continue each copy's own RNG stream. See ``_SuperSuitFixes`` for what
    is patched.
    """
    import supersuit as ss

    env = barswarm_v0.parallel_env(**env_kwargs)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, n_envs, num_cpus=num_cpus, base_class="stable_baselines3")
    venv = _SuperSuitFixes(venv)
    venv.seed(seed)
    return VecMonitor(venv)
