"""An RLlib checkpoint of ``training.rllib_train`` as a barswarm policy: ``policy(observations) -> actions``.

``load_rllib_policy(path, env=None)`` takes a run directory of ``training.rllib_train``
(its latest checkpoint is used) or one of its checkpoints (``checkpoints/iter_<K>/``).
It rebuilds nothing of the Algorithm: only the shared RLModule is read
(``RLModule.from_checkpoint``; Ray is imported, no Ray session is started), and it acts
deterministically: the mean of the Gaussian action distribution, mapped to the action
box and clipped as RLlib's env runners do. The env config comes from the saved
``config.json``; with ``env`` it refuses, in one line (``ValueError``), an env whose
observations do not fit the checkpoint.

``is_rllib_checkpoint(path)`` tells, without importing Ray, whether a path is such a
run or checkpoint (``training.load_policy`` and ``training.compare`` dispatch on it).
``resolve_model``, ``read_run_config`` and ``load_policy`` have the signatures of their
namesakes in ``training.sb3.policy`` (the SB3 loader).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.layout import LayoutChecked, LayoutMismatchError
from ..core.run_dir import CONFIG_NAME

CHECKPOINT_DIR = "checkpoints"
#: File that ``Algorithm.save_to_path`` writes at the top of every checkpoint.
RLLIB_MARKER = "rllib_checkpoint.json"
#: Where the RLModule of a policy sits inside an Algorithm checkpoint.
MODULE_SUBDIR = ("learner_group", "learner", "rl_module")
LIBRARY = "rllib"


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def is_rllib_checkpoint(path) -> bool:
    """True for a run directory of ``training.rllib_train`` or one of its checkpoints (no Ray import)."""
    path = Path(path)
    if not path.is_dir():
        return False
    if (path / RLLIB_MARKER).is_file():
        return True
    cfg = _read_json(path / CONFIG_NAME) if (path / CONFIG_NAME).is_file() else None
    return isinstance(cfg, dict) and cfg.get("library") == LIBRARY


def _latest_checkpoint(run_dir: Path, cfg: dict) -> Path:
    if cfg.get("latest_checkpoint"):
        path = run_dir / cfg["latest_checkpoint"]
        if (path / RLLIB_MARKER).is_file():
            return path
    found = sorted(p for p in (run_dir / CHECKPOINT_DIR).glob("iter_*") if (p / RLLIB_MARKER).is_file())
    if not found:
        raise FileNotFoundError(f"no RLlib checkpoint in {run_dir / CHECKPOINT_DIR} (iter_<K>/{RLLIB_MARKER})")
    return found[-1]


def resolve_model(path) -> tuple[Path, Path]:
    """``(run_dir, checkpoint_dir)`` for a run directory or one of its checkpoints."""
    path = Path(path).resolve()
    if (path / RLLIB_MARKER).is_file():
        run_dir = path.parent.parent if path.parent.name == CHECKPOINT_DIR else path
        if not (path / CONFIG_NAME).is_file() and not (run_dir / CONFIG_NAME).is_file():
            raise FileNotFoundError(
                f"no {CONFIG_NAME} in or beside the RLlib checkpoint {path}: cannot rebuild its env "
                "(checkpoints of training.rllib_train carry one)"
            )
        return run_dir, path
    cfg = _read_json(path / CONFIG_NAME)
    if not isinstance(cfg, dict) or cfg.get("library") != LIBRARY:
        raise FileNotFoundError(f"{path} is neither an RLlib checkpoint nor a run directory of training.rllib_train")
    return path, _latest_checkpoint(path, cfg)


def read_run_config(path) -> dict:
    """The ``config.json`` of a run or checkpoint (the checkpoint's own copy first)."""
    path = Path(path)
    if path.name == CONFIG_NAME:
        return json.loads(path.read_text())
    run_dir, checkpoint = resolve_model(path)
    own = checkpoint / CONFIG_NAME if path.resolve() == checkpoint else run_dir / CONFIG_NAME
    return json.loads((own if own.is_file() else run_dir / CONFIG_NAME).read_text())


class RLlibPolicy(LayoutChecked):
    """Deterministic actions of an RLlib RLModule for a dict of barswarm observations."""

    KIND = "RLlib checkpoint"

    def __init__(self, module, run_config: dict, name: str = "rllib"):
        self.module = module
        self._set_layout(run_config, module.observation_space.shape[0], name)
        space = module.action_space
        self._low = np.asarray(space.low, dtype=np.float32)
        self._high = np.asarray(space.high, dtype=np.float32)
        self._dist_cls = module.get_inference_action_dist_cls()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(n, action_size)`` float32 within the action box for stacked observations ``(n, obs_size)``."""
        import torch
        from ray.rllib.core.columns import Columns

        batch = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        with torch.no_grad():
            inputs = self.module.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
            mean = self._dist_cls.from_logits(inputs).to_deterministic().sample()
        mean = mean.numpy().astype(np.float32)
        # RLlib's default normalize_actions: the module acts in [-1, 1], mapped to the box, then clipped
        actions = self._low + (mean + 1.0) * (self._high - self._low) / 2.0
        return np.clip(actions, self._low, self._high).astype(np.float32)


def load_rllib_policy(checkpoint_dir, env=None) -> RLlibPolicy:
    """Load the shared RLModule of an RLlib run or checkpoint; with ``env``, refuse an env that does not fit."""
    run_dir, checkpoint = resolve_model(checkpoint_dir)
    run_config = read_run_config(checkpoint)
    policy_id = run_config.get("policy_id", "shared")
    module_dir = checkpoint.joinpath(*MODULE_SUBDIR, policy_id)
    if not module_dir.is_dir():
        raise FileNotFoundError(f"{checkpoint} holds no RLModule {policy_id!r} (looked for {module_dir})")
    from ray.rllib.core.rl_module.rl_module import RLModule

    module = RLModule.from_checkpoint(str(module_dir))
    module.eval()
    expected = int(run_config["observation"]["size"])
    if module.observation_space.shape != (expected,):
        raise LayoutMismatchError(
            f"{checkpoint} has observation shape {module.observation_space.shape} "
            f"but its config.json says ({expected},)"
        )
    policy = RLlibPolicy(module, run_config, name=str(checkpoint_dir))
    if env is not None:
        policy.check_env(env)
    return policy


#: ``training.sb3.policy``'s name, for callers that pick a loader module (``training.compare``).
load_policy = load_rllib_policy
