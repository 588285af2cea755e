"""barswarm as RLlib's env runners see it, and where each of their episodes gets its seed.

Imported only where Ray is (``training.rllib_train`` registers ``make_env`` with Ray).
The env is ``ParallelPettingZooEnv(barswarm_v0.parallel_env(**env_config))``; with ``--shield``
the env config also holds ``shield`` (``training.core.shield.ShieldTraining.record``) and the
parallel env is wrapped in ``baselines.safety.ShieldedEnv`` (filter and penalty) in every env
runner, where the step runs.

Seeds (Ray 2.61, read from its source): an env runner seeds ``random``/numpy/torch with
``config.seed + worker_index`` and resets its vector env with that seed once, which gives
sub-env ``i`` the seed ``config.seed + worker_index + i``; later resets pass no seed. With
2 runners x 2 sub-envs, sub-env 1 of runner 1 and sub-env 0 of runner 2 both got
``seed + 2`` and played the same episodes. The sub-envs are all built from one
``EnvContext`` (``vector_index`` stays 0), so the env creator cannot tell them apart;
``assign_seeds`` (called from the ``on_environment_created`` callback, which sees the
vector env) gives sub-env ``i`` of runner ``k`` its copy number ``training.core.seeds.rllib_slot``
and an ``EpisodeSeeds`` stream: from then on every reset, whatever seed RLlib passes,
starts episode ``e`` from ``config.seed + slot + e * n_slots``.
"""

from __future__ import annotations

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

from barswarm_env import barswarm_v0

from ..core.seeds import EpisodeSeeds, rllib_n_slots, rllib_slot
from ..core.shield import RECORD_KEY, from_record


class SeededPettingZooEnv(ParallelPettingZooEnv):
    """RLlib's PettingZoo wrapper whose resets take their seeds from ``seeds`` once it is set."""

    seeds: EpisodeSeeds | None = None

    def reset(self, *, seed=None, options=None):
        if self.seeds is not None:
            seed = self.seeds.next()
        return super().reset(seed=seed, options=options)


def make_env(env_config) -> SeededPettingZooEnv:
    """Ray's env creator: the barswarm ParallelEnv behind RLlib's PettingZoo wrapper."""
    env_config = dict(env_config)
    shield = from_record({RECORD_KEY: env_config.pop(RECORD_KEY, None)})
    par_env = barswarm_v0.parallel_env(**env_config)
    if shield is not None:
        from baselines.safety import ShieldedEnv

        par_env = ShieldedEnv(par_env, shield.settings, shield.penalty)
    env = SeededPettingZooEnv(par_env)
    # The wrapper takes its agent list from a set (an order that changes between processes),
    # and Ray 2.40 leaves it empty: use the env's own order.
    env.agents = list(par_env.possible_agents)
    env.possible_agents = list(par_env.possible_agents)
    return env


def sub_envs(vector_env) -> list:
    """The ``SeededPettingZooEnv`` of each sub-env of an env runner's vector env."""
    envs = getattr(vector_env, "envs", None)
    return [getattr(e, "unwrapped", e) for e in (envs if envs is not None else [vector_env])]


def assign_seeds(env_runner, vector_env) -> None:
    """Give every sub-env of a sampling env runner its ``EpisodeSeeds`` (from ``config.seed``)."""
    cfg = env_runner.config
    if cfg.seed is None or getattr(cfg, "in_evaluation", False):
        return
    runners, per_runner = cfg.num_env_runners, cfg.num_envs_per_env_runner
    n_slots = rllib_n_slots(runners, per_runner)
    for i, env in enumerate(sub_envs(vector_env)):
        slot = rllib_slot(env_runner.worker_index or 0, i, runners, per_runner)
        if isinstance(env, SeededPettingZooEnv):
            env.seeds = None if slot is None else EpisodeSeeds(int(cfg.seed), slot, n_slots)


def _last_seeds(env_runner) -> list[int]:
    env = getattr(env_runner, "env", None)
    if env is None:
        return []
    return [e.seeds.last for e in sub_envs(env) if getattr(e, "seeds", None) is not None and e.seeds.last is not None]


def last_seed_used(algo) -> int | None:
    """The largest env seed that an episode of ``algo``'s sampling env runners has started from (None: none yet)."""
    group = algo.env_runner_group
    foreach = getattr(group, "foreach_env_runner", None) or group.foreach_worker  # Ray 2.40
    lasts = foreach(_last_seeds, local_env_runner=algo.config.num_env_runners == 0)
    seeds = [s for per_runner in lasts for s in per_runner]
    return max(seeds) if seeds else None
