"""Training over varied swarm sizes: ``BarSwarmVecEnv`` groups of different N as one SB3 VecEnv.

``MixedSizeVecEnv(config, sizes=(3, 5, 10, 20), n_envs=4, seed=s)`` holds one
``BarSwarmVecEnv`` per size (``n_envs`` copies of N bars each, N fixed per copy); every
slot of every group is acted on by the same policy (parameter sharing over all sizes).
Each group's env is ``config`` with ``n_bars = N`` at the density of ``config``:
``spawn_size * sqrt(N / n_bars)`` (not for an orchard, which keeps its spawn region) and
``max_cycles * sqrt(N / n_bars)`` (never shorter
than ``config.max_cycles``), the scaling rule of ``barswarm_env.sizing`` taken relative
to ``config``; with ``size_reward="pairs"`` each group's ``reward_scale`` is also multiplied by
``n (n - 1) / (N (N - 1))`` (``n = config.n_bars``), see ``SIZE_REWARDS``; every group
observes ``n_slots`` neighbour slots (default: the largest N - 1, so that every group
observes all its neighbours). A group of N - 1 < n_slots bars gives N - 1 slots; its
observations are padded with absent slots (all zeros, ``present = 0``) up to ``n_slots``,
also in ``terminal_observation``.

Slots are ordered group by group (sizes in the given order), inside a group as in
``BarSwarmVecEnv``. Seeds: group g runs ``BarSwarmVecEnv``'s seed stream from
``seed + g * GROUP_SEED_STRIDE``; ``seeds_used`` is the (first, last) span over all groups.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from barswarm_env import make_config
from barswarm_env.observations import ObservationLayout
from barswarm_env.scenarios.registry import scenario_class

from .vec_env import BarSwarmVecEnv

#: Distance between the first env seeds of consecutive size groups (each group's stream stays inside it).
GROUP_SEED_STRIDE = 100_000
#: How each size group's ``reward_scale`` is set. "same": that of ``config`` for every size.
#: "pairs": times n (n - 1) / (N (N - 1)), n = ``config.n_bars``: a bar's potential share sums
#: about N - 1 pair terms of squared distances that grow like N (spawn side ~ sqrt(N)), so its
#: rewards grow like N (N - 1) while the collision penalty and the action cost do not; this
#: puts every size's potential rewards on the scale of the ``n``-bar env.
SIZE_REWARDS = ("same", "pairs")


def size_reward_factor(config, n_bars: int, size_reward: str = "same") -> float:
    """The factor on ``config.reward_scale`` for the ``n_bars`` group (``SIZE_REWARDS``)."""
    if size_reward not in SIZE_REWARDS:
        raise ValueError(f"size_reward={size_reward!r} is invalid: choose from {', '.join(SIZE_REWARDS)}")
    if size_reward == "same":
        return 1.0
    n = config.n_bars
    return n * (n - 1) / (n_bars * (n_bars - 1))


def sized_config(config, n_bars: int, n_slots: int, size_reward: str = "same"):
    """``config`` with ``n_bars`` bars at its density, its episode length scaled likewise, ``n_slots`` observed.

    ``size_reward`` sets the group's ``reward_scale`` (``SIZE_REWARDS``).
    """
    if isinstance(n_bars, bool) or not isinstance(n_bars, int) or n_bars < 2:
        raise ValueError(f"sizes: {n_bars!r} is invalid: every size must be an int >= 2")
    factor = math.sqrt(n_bars / config.n_bars)
    reward_scale = config.reward_scale * size_reward_factor(config, n_bars, size_reward)
    sized = {
        "n_bars": n_bars,
        "max_cycles": max(config.max_cycles, math.ceil(config.max_cycles * factor)),
        "observed_neighbors": n_slots,
        "reward_scale": reward_scale,
    }
    if scenario_class(config.scenario).uses_spawn_size:  # an orchard keeps its own spawn region
        sized["spawn_size"] = config.spawn_size * factor
    return make_config(**{**config.to_dict(), **sized})


def pad_slots(obs: np.ndarray, width: int) -> np.ndarray:
    """Observations of a smaller swarm widened to ``width`` by appended absent (all-zero) neighbour slots.

    ``MixedSizeVecEnv`` pads each group's rows so; ``training.sb3.imitation`` pads the
    demonstrations of smaller swarms the same way.
    """
    if obs.shape[-1] == width:
        return obs
    out = np.zeros(obs.shape[:-1] + (width,), dtype=obs.dtype)
    out[..., : obs.shape[-1]] = obs
    return out


class MixedSizeVecEnv(VecEnv):
    """Groups of ``n_envs`` copies for each swarm size, one SB3 ``VecEnv`` with a common slot count."""

    def __init__(
        self, config, sizes, n_envs: int = 1, seed: int | None = 0, n_slots: int | None = None, size_reward="same"
    ):
        sizes = list(sizes)
        if not sizes:
            raise ValueError("sizes=[] is invalid: give at least one swarm size")
        for n in sizes:
            sized_config(config, n, 1, size_reward)  # validates every size before any env is built
        if len(set(sizes)) != len(sizes):
            raise ValueError(f"sizes={sizes} is invalid: every size at most once (use n_envs for more copies)")
        n_slots = max(sizes) - 1 if n_slots is None else n_slots
        if isinstance(n_slots, bool) or not isinstance(n_slots, int) or n_slots < 1:
            raise ValueError(f"n_slots={n_slots!r} is invalid: must be an int >= 1")
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1 - GROUP_SEED_STRIDE * len(sizes)))
        self.sizes = sizes
        self.configs = [sized_config(config, n, n_slots, size_reward) for n in sizes]
        self.groups = [
            BarSwarmVecEnv(n_envs=n_envs, seed=seed + g * GROUP_SEED_STRIDE, config=c)
            for g, c in enumerate(self.configs)
        ]
        self.obs_layout = ObservationLayout(n_slots, self.groups[0].obs_layout.body_fields)
        self.config = config
        self.n_copies = n_envs
        counts = [g.num_envs for g in self.groups]
        self._bounds = np.concatenate(([0], np.cumsum(counts)))
        self._widths = [g.obs_layout.size for g in self.groups]
        self.base_seed, self.first_episode = int(seed), 0
        super().__init__(int(self._bounds[-1]), self.obs_layout.space(), self.groups[0].action_space)

    # ----------------------------------------------------------------- helpers
    def _rows(self, g: int) -> slice:
        return slice(int(self._bounds[g]), int(self._bounds[g + 1]))

    def _pad(self, obs: np.ndarray) -> np.ndarray:
        """One group's observations (rows, its width) as (rows, common width), absent slots appended."""
        return pad_slots(obs, self.obs_layout.size)

    def _locate(self, indices) -> list[tuple[int, int]]:
        """(group, index inside the group) of each requested slot."""
        idx = np.asarray(self._get_indices(indices), dtype=np.int64)
        groups = np.searchsorted(self._bounds, idx, side="right") - 1
        return [(int(g), int(i - self._bounds[g])) for g, i in zip(groups, idx)]

    # ----------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None, first_episode: int = 0) -> list[int]:
        """Restart every group's stream at the next ``reset()``: group g from ``seed + g * GROUP_SEED_STRIDE``."""
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1 - GROUP_SEED_STRIDE * len(self.sizes)))
        self.base_seed, self.first_episode = int(seed), int(first_episode)
        return [s for g, env in enumerate(self.groups) for s in env.seed(seed + g * GROUP_SEED_STRIDE, first_episode)]

    @property
    def seeds_used(self) -> tuple[int, int] | None:
        """(first, last) seed over the episodes every group started since ``seed()``; None before any."""
        spans = [g.seeds_used for g in self.groups if g.seeds_used is not None]
        if not spans:
            return None
        return min(s[0] for s in spans), max(s[1] for s in spans)

    # -------------------------------------------------------------------- API
    def reset(self) -> np.ndarray:
        obs = np.zeros((self.num_envs, self.obs_layout.size), dtype=np.float32)
        self.reset_infos = []
        for g, env in enumerate(self.groups):
            obs[self._rows(g), : self._widths[g]] = env.reset()
            self.reset_infos += env.reset_infos
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, *self.action_space.shape):
            raise ValueError(
                f"actions have shape {actions.shape}: expected ({self.num_envs}, {self.action_space.shape[0]}) "
                "= (slots over all sizes, action size)"
            )
        for g, env in enumerate(self.groups):
            env.step_async(actions[self._rows(g)])

    def step_wait(self):
        obs = np.zeros((self.num_envs, self.obs_layout.size), dtype=np.float32)
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = []
        for g, env in enumerate(self.groups):
            rows = self._rows(g)
            obs[rows, : self._widths[g]], rewards[rows], dones[rows], group_infos = env.step_wait()
            for info in group_infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = self._pad(info["terminal_observation"])
            infos += group_infos
        return obs, rewards, dones, infos

    def close(self) -> None:
        for env in self.groups:
            env.close()

    # ------------------------------------------------- attributes and methods
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [self.groups[g].get_attr(attr_name, i)[0] for g, i in self._locate(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for g, i in self._locate(indices):
            self.groups[g].set_attr(attr_name, value, i)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Called once per copy owning a requested slot; its result repeated for each of its slots."""
        results: dict[tuple[int, int], Any] = {}
        out = []
        for g, i in self._locate(indices):
            copy = (g, i // self.groups[g].n_agents)
            if copy not in results:
                results[copy] = self.groups[g].env_method(method_name, *method_args, indices=i, **method_kwargs)[0]
            out.append(results[copy])
        return out

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> list[np.ndarray]:
        return [frame for env in self.groups for frame in env.get_images()]
