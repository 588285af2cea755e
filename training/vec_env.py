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
* Seeding: episode ``e`` of copy ``m`` starts from ``reset(seed=seed + m + e * M)``
  (``e`` counts from ``first_episode``), so a run's training seeds are the
  contiguous range ``seed ... seed + M * episodes - 1`` (``seeds_used``).
  ``seed(s)`` restarts that stream at the next ``reset()``.

The hot path calls each copy's ``step_array`` (the env's ``step`` without
per-agent dicts) on a slice of the action array and copies its observation
array into one preallocated buffer; the only per-slot Python work is the info
dicts SB3's VecEnv contract requires.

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


class BarSwarmVecEnv(VecEnv):
    """M barswarm copies x N bars as one SB3 ``VecEnv`` of ``M * N`` parameter-shared slots."""

    def __init__(self, n_envs: int = 1, seed: int | None = 0, render_mode: str | None = None, **env_kwargs):
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs={n_envs!r} is invalid: must be an int >= 1")
        self.envs = [barswarm_v0.parallel_env(render_mode=render_mode, **env_kwargs) for _ in range(n_envs)]
        base = self.envs[0].unwrapped
        self.config = base.config
        self.obs_layout = base.obs_layout
        self.agents = list(base.possible_agents)
        self.n_copies = n_envs
        self.n_agents = n = len(self.agents)
        super().__init__(n_envs * n, base.observation_space(self.agents[0]), base.action_space(self.agents[0]))
        size = self.observation_space.shape[0]
        self._obs = np.zeros((self.num_envs, size), dtype=np.float32)
        self._obs_copy = self._obs.reshape(n_envs, n, size)  # view: copy m's rows
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs, dtype=np.float64)
        self._lengths = np.zeros(n_envs, dtype=np.int64)
        self._started = np.zeros(n_envs)
        self._episode = np.zeros(n_envs, dtype=np.int64)  # episodes started by each copy (next one's index)
        self._needs_reset = True
        self.seed(seed)

    # ----------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None, first_episode: int = 0) -> list[int]:
        """Restart the seed stream at the next ``reset()``: copy m's episode e uses ``seed + m + e * M``."""
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))
        self.base_seed = int(seed)
        self.first_episode = int(first_episode)
        self._episode[:] = first_episode
        self._needs_reset = True
        return [self.base_seed + m + first_episode * self.n_copies for m in range(self.n_copies)]

    def _episode_seed(self, m: int) -> int:
        return self.base_seed + m + int(self._episode[m]) * self.n_copies

    @property
    def seeds_used(self) -> tuple[int, int] | None:
        """(first, last) seed of the episodes started since ``seed()``; None before the first reset."""
        started = int(self._episode.max()) - self.first_episode
        if started <= 0:
            return None
        first = self.base_seed + self.first_episode * self.n_copies
        return first, self.base_seed + int(self._episode.max()) * self.n_copies - 1

    # -------------------------------------------------------------------- API
    def _reset_copy(self, m: int) -> list[dict]:
        obs, infos = self.envs[m].reset(seed=self._episode_seed(m), options=self._options[m] or None)
        self._episode[m] += 1
        self._obs_copy[m] = np.stack([obs[a] for a in self.agents])
        self._returns[m * self.n_agents : (m + 1) * self.n_agents] = 0.0
        self._lengths[m] = 0
        self._started[m] = time.perf_counter()
        return [dict(infos.get(a, {})) for a in self.agents]

    def reset(self) -> np.ndarray:
        infos = []
        for m in range(self.n_copies):
            infos.extend(self._reset_copy(m))
        self.reset_infos = infos
        self._needs_reset = False
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, *self.action_space.shape):
            raise ValueError(
                f"actions have shape {actions.shape}: expected ({self.num_envs}, {self.action_space.shape[0]}) "
                f"= (n_envs * n_bars, action size)"
            )
        self._actions = actions

    def step_wait(self):
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first")
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        n = self.n_agents
        rewards = np.empty(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = []
        for m, env in enumerate(self.envs):
            rows = slice(m * n, (m + 1) * n)
            obs, reward, new_contacts, truncated = env.step_array(self._actions[rows])
            rewards[rows] = reward
            self._obs_copy[m] = obs
            slot_infos = [{"new_contacts": c} for c in new_contacts.tolist()]
            self._returns[rows] += rewards[rows]
            self._lengths[m] += 1
            if truncated:  # every agent of a copy ends together (barswarm never terminates)
                elapsed = round(time.perf_counter() - self._started[m], 6)
                for k, inf in enumerate(slot_infos):
                    inf["terminal_observation"] = self._obs_copy[m, k].copy()
                    inf["TimeLimit.truncated"] = True
                    inf["episode"] = {"r": float(self._returns[m * n + k]), "l": int(self._lengths[m]), "t": elapsed}
                dones[rows] = True
                for inf, reset_info in zip(slot_infos, self._reset_copy(m)):
                    inf.update(reset_info)
            infos.extend(slot_infos)
        self._actions = None
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    # ------------------------------------------------- attributes and methods
    def _copies(self, indices) -> list[int]:
        """Copy index of each requested slot."""
        return [int(i) // self.n_agents for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """Attribute of the copy that owns each slot (one value per slot)."""
        values = {}
        out = []
        for m in self._copies(indices):
            if m not in values:
                values[m] = getattr(self.envs[m], attr_name)
            out.append(values[m])
        return out

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set the attribute once on every copy that owns one of the slots."""
        for m in sorted(set(self._copies(indices))):
            setattr(self.envs[m], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call the method once per copy owning one of the slots; its result is repeated for each slot."""
        results = {}
        out = []
        for m in self._copies(indices):
            if m not in results:
                results[m] = getattr(self.envs[m], method_name)(*method_args, **method_kwargs)
            out.append(results[m])
        return out

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """The copies are raw PettingZoo ParallelEnvs: never wrapped in a gymnasium wrapper."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> list[np.ndarray]:
        """One frame per copy (not per slot), with ``render_mode="rgb_array"``."""
        return [env.render() for env in self.envs]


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


def make_supersuit_vec_env(n_envs: int = 1, seed: int | None = 0, **env_kwargs) -> VecEnv:
    """The same M x N slots through SuperSuit (PettingZoo's SB3 tutorial route), with ``VecMonitor``.

    Seeds: copy m's first episode uses ``seed + m`` (SuperSuit's ConcatVecEnv rule); later episodes
    continue each copy's own RNG stream. See ``_SuperSuitFixes`` for what is patched.
    """
    import supersuit as ss

    env = barswarm_v0.parallel_env(**env_kwargs)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, n_envs, num_cpus=0, base_class="stable_baselines3")
    venv = _SuperSuitFixes(venv)
    venv.seed(seed)
    return VecMonitor(venv)
