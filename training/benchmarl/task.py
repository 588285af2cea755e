"""barswarm as a BenchMARL task family ``barswarm`` (needs the ``benchmarl`` extra).

``BarSwarmTask`` is BenchMARL's task enum, one member per scenario of
``barswarm_env.construction.SCENARIO_PRESETS`` (``PAPER_SIMULATION``: the paper's 10
bars; ``PAPER_EXPERIMENT``: its 3-bar robot experiment; ``RANDOM``: the env's
default); each has a YAML config in ``training/benchmarl/conf/task/barswarm/``
whose keys are ``BarSwarmConfig`` fields (``null`` keeps the scenario's value) and
the task option ``neighbor_sets`` (``TASK_OPTIONS``). Use it like BenchMARL's own tasks::

    task = BarSwarmTask.PAPER_SIMULATION.get_from_yaml()       # or .get_task({"scenario": ..., ...})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
               model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
               seed=0, config=experiment_config, callbacks=[SwarmMetricsCallback()]).run()

Importing this module also registers ``barswarm/<scenario>`` in BenchMARL's
``task_config_registry`` (what its hydra loader looks up); the command line is
``python -m training.benchmarl_run`` (``training.benchmarl_run``).

Each env BenchMARL asks for is ``num_envs`` barswarm TorchRL envs
(``training.benchmarl.torchrl_env.make_torchrl_env``, group ``"bar"``, with the state and the
swarm metrics) in a ``SerialEnv``; sub-env ``k`` is seeded with ``seed + k`` once
(BenchMARL's own PettingZoo tasks give every sub-env the same seed) and its later
episodes continue that env's random stream. ``training_seeds(seed, n)`` is that
range (``training.compare`` checks held-out seeds against it).

Swarm metrics are logged next to the return: every collected batch through the
task's ``log_info`` (``collection/barswarm/<metric>``, the mean over the episodes
that ended in the batch), and every evaluation by ``SwarmMetricsCallback``
(``eval/barswarm/<metric>``, the mean over the evaluation episodes of their last
step). The metrics are ``training.benchmarl.torchrl_env.SWARM_KEYS``.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import torch
import yaml
from benchmarl.environments import Task, TaskClass, task_config_registry
from benchmarl.experiment.callback import Callback
from torchrl.data import Composite
from torchrl.envs import SerialEnv

from barswarm_env import make_config

from ..core.shield import rollout_stats, shield_training
from .torchrl_env import GROUP, METRICS_KEY, NEIGHBORS_KEY, OWN_KEY, SWARM_KEYS, make_torchrl_env

ENV_NAME = "barswarm"
CONF_DIR = Path(__file__).resolve().parent / "conf"
TASK_CONF_DIR = CONF_DIR / "task" / ENV_NAME
LOG_PREFIX = ENV_NAME
#: Task config keys that are not ``BarSwarmConfig`` fields: ``neighbor_sets`` (bool) gives the models
#: ``("bar", "own")`` and ``("bar", "neighbors")`` (for DeepSets) instead of ``("bar", "observation")``;
#: ``shield`` (bool), ``shield_penalty`` (W, null: ``ShieldTraining.penalty``) and ``shield_settings``
#: (``ShieldSettings`` fields) put the safety filter in the loop (``training.core.shield``).
TASK_OPTIONS = {"neighbor_sets": False, "shield": False, "shield_penalty": None, "shield_settings": {}}


def training_seeds(seed: int, n_envs: int) -> list[int]:
    """``[first, last]`` seed that ``get_env_fun(num_envs=n_envs, seed=seed)`` resets its sub-envs with."""
    return [int(seed), int(seed) + int(n_envs) - 1]


def _make_batched(config, num_envs: int, seed, device, neighbor_sets: bool = False, shield=None):
    """``num_envs`` barswarm TorchRL envs in a SerialEnv, sub-env k seeded with ``seed + k``."""
    fns = [
        partial(
            make_torchrl_env,
            config=config,
            seed=None if seed is None else seed + k,
            device=device,
            neighbor_sets=neighbor_sets,
            shield=shield,
        )
        for k in range(num_envs)
    ]
    return SerialEnv(num_envs, fns, device=device)


class BarSwarmClass(TaskClass):
    """How BenchMARL builds and reads a barswarm env (continuous actions, group ``"bar"``, global state)."""

    def env_config(self):
        """The ``BarSwarmConfig`` of this task (validated: bad fields raise ``TypeError``/``ValueError``)."""
        fields = {k: v for k, v in (self.config or {}).items() if v is not None and k not in TASK_OPTIONS}
        fields.setdefault("scenario", self.name.lower())
        self.options()
        return make_config(**fields)

    def options(self) -> dict:
        """The task options (``TASK_OPTIONS``, defaults filled in), validated."""
        options = {k: (self.config or {}).get(k, default) for k, default in TASK_OPTIONS.items()}
        for name in ("neighbor_sets", "shield"):
            if not isinstance(options[name], bool):
                raise TypeError(f"{name} must be true or false, got {options[name]!r}")
        self.shield()
        return options

    def shield(self):
        """The task's ``ShieldTraining`` (None without ``shield``); ``ValueError``/``TypeError`` naming the option."""
        cfg = self.config or {}
        penalty, settings = cfg.get("shield_penalty"), cfg.get("shield_settings") or {}
        if penalty is not None and (isinstance(penalty, bool) or not isinstance(penalty, (int, float))):
            raise TypeError(f"shield_penalty must be a number, got {penalty!r}")
        if not hasattr(settings, "items"):
            raise TypeError(f"shield_settings must be a mapping of ShieldSettings fields, got {settings!r}")
        items = [f"{k}={v}" for k, v in settings.items()]
        return shield_training(bool(cfg.get("shield", False)), penalty, items)

    def input_keys(self) -> list[str]:
        """The group's observation keys the models read."""
        return [OWN_KEY, NEIGHBORS_KEY] if self.options()["neighbor_sets"] else ["observation"]

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        if not continuous_actions:
            raise ValueError("barswarm has continuous actions only: choose an algorithm that supports them")
        neighbor_sets = self.options()["neighbor_sets"]
        return partial(_make_batched, self.env_config(), int(num_envs), seed, device, neighbor_sets, self.shield())

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env) -> bool:
        return False

    def max_steps(self, env) -> int:
        return self.env_config().max_cycles

    def group_map(self, env) -> dict[str, list[str]]:
        return {GROUP: [f"bar_{k}" for k in range(self.env_config().n_bars)]}

    def _select(self, env, group_keys=(), top_key: str | None = None) -> Composite | None:
        """The unbatched observation spec with only ``(GROUP, k)`` for ``k`` in ``group_keys`` and ``top_key``."""
        spec = env.full_observation_spec_unbatched.clone()
        for key in list(spec.keys()):
            if key == GROUP:
                for inner in list(spec[GROUP].keys()):
                    if inner not in group_keys:
                        del spec[GROUP][inner]
                if spec[GROUP].is_empty():
                    del spec[GROUP]
            elif key != top_key:
                del spec[key]
        return None if spec.is_empty() else spec

    def observation_spec(self, env) -> Composite:
        return self._select(env, group_keys=self.input_keys())

    def info_spec(self, env) -> Composite | None:
        return self._select(env, group_keys=["info"])

    def state_spec(self, env) -> Composite | None:
        return self._select(env, top_key="state")

    def action_spec(self, env) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    @staticmethod
    def log_info(batch) -> dict[str, float]:
        """Mean swarm metrics at the end of the episodes that finished in a collected batch; with the filter,
        its intervention rate and mean change over the batch's agent-steps (``shield_*``)."""
        out = shield_log_info(batch)
        done = batch.get(("next", "done"), None)
        if done is None or (METRICS_KEY not in batch.get("next").keys()):
            return out
        done = done.squeeze(-1)
        if not bool(done.any()):
            return out
        out.update(
            {
                f"collection/{LOG_PREFIX}/{k}": float(batch.get(("next", METRICS_KEY, k)).squeeze(-1)[done].mean())
                for k in SWARM_KEYS
            }
        )
        return out


def shield_log_info(batch) -> dict[str, float]:
    """``collection/barswarm/shield_<name>`` (``training.core.shield.STAT_NAMES``) of a batch; {} without the filter."""
    info = batch.get(("next", GROUP, "info"), None)
    if info is None or "shield_change" not in info.keys():
        return {}
    change, hit = info.get("shield_change"), info.get("shield_intervened")
    stats = rollout_stats(change.numel(), float(hit.float().sum()), float(change.sum()))
    return {f"collection/{LOG_PREFIX}/shield_{k}": v for k, v in stats.items()}


class BarSwarmTask(Task):
    """BenchMARL's enum of barswarm tasks: one per scenario, config in ``conf/task/barswarm``."""

    RANDOM = None
    PAPER_SIMULATION = None
    PAPER_EXPERIMENT = None
    ORCHARD = None
    ORCHARD_AGGREGATE = None
    ORCHARD_TRANSIT = None

    @staticmethod
    def associated_class():
        return BarSwarmClass

    def get_from_yaml(self, path: str | None = None) -> BarSwarmClass:
        """This task with its config read from ``path`` (default: the packaged YAML of the scenario)."""
        path = TASK_CONF_DIR / f"{self.name.lower()}.yaml" if path is None else Path(path)
        config = yaml.safe_load(path.read_text()) or {}
        task = self.get_task(config=config)
        task.env_config()  # refuse a bad config here, not inside BenchMARL's set-up
        return task


def register_benchmarl_tasks() -> None:
    """Add ``barswarm/<scenario>`` to BenchMARL's ``task_config_registry`` (idempotent)."""
    for task in BarSwarmTask:
        task_config_registry[f"{ENV_NAME}/{task.name.lower()}"] = task


def episode_end_metrics(rollouts) -> dict[str, float]:
    """Mean over evaluation rollouts of each swarm metric at the rollout's last step."""
    finals = [r.get(("next", METRICS_KEY))[-1] for r in rollouts if METRICS_KEY in r.get("next").keys()]
    if not finals:
        return {}
    stacked = torch.stack(finals)
    return {k: float(stacked.get(k).mean()) for k in SWARM_KEYS}


class SwarmMetricsCallback(Callback):
    """Logs ``eval/barswarm/<metric>`` (mean over the evaluation episodes) after every BenchMARL evaluation."""

    def __init__(self):
        super().__init__()
        self.history: list[dict] = []

    def on_evaluation_end(self, rollouts) -> None:
        metrics = episode_end_metrics(rollouts)
        if not metrics:
            return
        self.history.append({"frames": int(self.experiment.total_frames), **metrics})
        to_log = {f"eval/{LOG_PREFIX}/{k}": v for k, v in metrics.items()}
        self.experiment.logger.log(to_log, step=self.experiment.n_iters_performed)


register_benchmarl_tasks()
