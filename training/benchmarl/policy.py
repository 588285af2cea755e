"""A BenchMARL-trained barswarm policy: exported by ``export_policy``, loaded as ``policy(observations) -> actions``.

``export_policy(experiment, out)`` writes a policy directory: ``policy.pt`` (the
group's actor, ``torch.save`` of the module: a pickle, so load only files you
trust) and ``config.json`` (``"library": "benchmarl"``, the env config, the
observation layout, algorithm and model names, frames, wall time, package
versions and the seeds training reset its envs with). ``training.benchmarl_run``
exports to ``<experiment folder>/barswarm_policy`` after every run.

``load_benchmarl_policy(path, env=None)`` takes that directory, or the BenchMARL
experiment folder holding it, and acts deterministically as BenchMARL's
evaluation does (``ExplorationType.DETERMINISTIC``: for MAPPO/IPPO the tanh of
the Gaussian mean, within the action box), for every bar at once (DeepSets and
GNN models see the whole group, as in training). With ``env`` it refuses, in one
line (``ValueError``), an env whose observations or number of bars do not fit.

``is_benchmarl_run(path)`` tells, without importing torch, whether a path is such
a directory (``training.load_policy`` and ``training.compare`` dispatch on it);
``resolve_model``, ``read_run_config`` and ``load_policy`` have the signatures of
their namesakes in ``training.sb3.policy``.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from barswarm_env import embodiments

from ..core.layout import LayoutChecked, LayoutMismatchError
from ..core.run_dir import CONFIG_NAME, write_json

LIBRARY = "benchmarl"
POLICY_NAME = "policy.pt"
#: Where ``training.benchmarl_run`` exports inside a BenchMARL experiment folder.
EXPORT_SUBDIR = "barswarm_policy"


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _policy_dir(path: Path) -> Path | None:
    for candidate in (path, path / EXPORT_SUBDIR):
        cfg = _read_json(candidate / CONFIG_NAME) if (candidate / CONFIG_NAME).is_file() else None
        if isinstance(cfg, dict) and cfg.get("library") == LIBRARY:
            return candidate
    return None


def is_benchmarl_run(path) -> bool:
    """True for a policy directory of ``export_policy`` or a BenchMARL experiment folder holding one."""
    path = Path(path)
    return path.is_dir() and _policy_dir(path) is not None


def resolve_model(path) -> tuple[Path, Path]:
    """``(run_dir, policy.pt)`` for a policy directory, its ``policy.pt``, or the experiment folder holding one.

    ``run_dir`` is the policy directory, or the BenchMARL experiment folder when the policy
    sits in its ``barswarm_policy/`` (so the folder's name labels the run).
    """
    path = Path(path).resolve()
    if path.name == POLICY_NAME and path.is_file():
        path = path.parent
    run_dir = _policy_dir(path) if path.is_dir() else None
    if run_dir is None:
        raise FileNotFoundError(
            f"{path} is not a BenchMARL barswarm policy (a directory with a {CONFIG_NAME} of library "
            f"{LIBRARY!r}, or an experiment folder with {EXPORT_SUBDIR}/)"
        )
    model = run_dir / POLICY_NAME
    if not model.is_file():
        raise FileNotFoundError(f"no {POLICY_NAME} in {run_dir}")
    if run_dir.name == EXPORT_SUBDIR:  # inside a BenchMARL experiment folder: that folder names the run
        run_dir = run_dir.parent
    return run_dir, model


def read_run_config(path) -> dict:
    """The ``config.json`` of a policy directory (or of the experiment folder's export)."""
    path = Path(path)
    if path.name == CONFIG_NAME:
        return json.loads(path.read_text())
    return json.loads((resolve_model(path)[1].parent / CONFIG_NAME).read_text())


class BenchMARLPolicy(LayoutChecked):
    """Deterministic actions of a BenchMARL actor for a dict of barswarm observations (all bars at once)."""

    KIND = "BenchMARL policy"

    def __init__(self, module, run_config: dict, name: str = "benchmarl"):
        self.module = module
        self.group = run_config["group"]
        self.agents = list(run_config["agents"])
        self.inputs = list(run_config.get("inputs", ["observation"]))
        self._set_layout(run_config, run_config["observation"]["size"], name)
        self._layout = embodiments.get(run_config["env"]["embodiment"]).observation_layout(self.n_slots)

    def check_env(self, env) -> None:
        super().check_env(env)
        n = getattr(env, "unwrapped", env).config.n_bars
        if n != len(self.agents):
            raise LayoutMismatchError(
                f"{self.KIND} {self.name!r} acts for {len(self.agents)} bars (trained with n_bars="
                f"{len(self.agents)}) but the env has n_bars={n}: evaluate it on the env of its config.json"
            )

    def __call__(self, observations: dict) -> dict:
        # the group's order (the order BenchMARL stacked the bars in), whatever the dict's order
        agents = self.agents if set(observations) == set(self.agents) else list(observations)
        if not agents:
            return {}
        act = self.act(np.stack([observations[a] for a in agents]))
        return {a: act[k] for k, a in enumerate(agents)}

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(n_bars, action size)`` float32 for the stacked observations ``(n_bars, obs size)``."""
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        from .torchrl_env import NEIGHBORS_KEY, OWN_KEY, split_observation

        obs = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        own, neighbors = split_observation(obs, self._layout)
        available = {"observation": obs, OWN_KEY: own, NEIGHBORS_KEY: neighbors}
        group = TensorDict({k: available[k] for k in self.inputs}, batch_size=obs.shape[:1])
        td = TensorDict({self.group: group}, batch_size=[])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            action = self.module(td).get((self.group, "action"))
        return action.numpy().astype(np.float32)


def load_benchmarl_policy(path, env=None, device: str = "cpu") -> BenchMARLPolicy:
    """Load an exported BenchMARL policy; with ``env``, refuse an env that does not fit."""
    import torch

    _, model_path = resolve_model(path)
    run_config = read_run_config(model_path.parent / CONFIG_NAME)
    module = torch.load(model_path, map_location=device, weights_only=False)  # a pickle: trusted files only
    module.eval()
    policy = BenchMARLPolicy(module, run_config, name=str(path))
    if env is not None:
        policy.check_env(env)
    return policy


#: ``training.sb3.policy``'s name, for callers that pick a loader module (``training.compare``).
load_policy = load_benchmarl_policy


def export_policy(experiment, out, group: str | None = None) -> Path:
    """Write ``policy.pt`` and ``config.json`` of a BenchMARL experiment on a barswarm task into ``out``."""
    import torch

    from barswarm_env import barswarm_v0

    from ..core.versions import package_versions
    from .task import BarSwarmClass, training_seeds

    task = experiment.task
    if not isinstance(task, BarSwarmClass):
        raise TypeError(f"export_policy needs an experiment on a barswarm task, got {type(task).__name__}")
    group = group or next(iter(experiment.group_map))
    config = task.env_config()
    env = barswarm_v0.parallel_env(config=config)
    layout = env.unwrapped.obs_layout
    on_policy = experiment.on_policy
    n_envs = max(experiment.config.n_envs_per_worker(on_policy), experiment.config.evaluation_episodes)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.save(copy.deepcopy(experiment.group_policies[group]).to("cpu"), out / POLICY_NAME)
    record = {
        "format": 1,
        "library": LIBRARY,
        "algo": experiment.algorithm_name,
        "model": experiment.model_name,
        "critic_model": experiment.critic_model_name,
        "task": f"{task.env_name()}/{task.name.lower()}",
        "group": group,
        "agents": list(experiment.group_map[group]),
        "inputs": task.input_keys(),
        "env": config.to_dict(),
        "observation": {"size": int(layout.size), "n_slots": int(layout.n_slots), "own_size": int(layout.own_size)},
        "action": {"size": int(env.action_space(env.possible_agents[0]).shape[0])},
        "normalize_obs": False,
        "seed": int(experiment.seed),
        "frames": int(experiment.total_frames),
        "iterations": int(experiment.n_iters_performed),
        "wall_time_s": round(float(experiment.total_time), 2),
        "experiment_folder": str(experiment.folder_name),
        "versions": package_versions("benchmarl", "torchrl", "tensordict"),
        # every sub-env (training and evaluation) is reset once with seed + k, k < n_envs; later episodes
        # continue that env's random stream
        "training_seeds": {"rollouts": [training_seeds(experiment.seed, n_envs)], "demonstrations": None},
        # the safety filter and penalty of the training envs (training.core.shield; None: without it)
        "shield": None if task.shield() is None else task.shield().record(),
    }
    write_json(out / CONFIG_NAME, record)
    return out
