"""BenchMARL's command line on barswarm (``python -m training.benchmarl_run`` or ``barswarm-benchmarl``).

The same hydra interface as BenchMARL's ``benchmarl/run.py``, with the barswarm
tasks added (``training.benchmarl.task``)::

    python -m training.benchmarl_run algorithm=mappo task=barswarm/paper_simulation model=layers/mlp

Algorithm, model and experiment configs are BenchMARL's own (on the search path
``pkg://benchmarl.conf``); the primary config ``training/benchmarl/conf/config.yaml``
adds ``torch_threads`` (default 1), ``export_dir`` and barswarm's experiment
defaults (csv logger, no rendering), and puts hydra's run folder under
``runs/benchmarl/``. Swarm metrics are logged per evaluation (``SwarmMetricsCallback``);
after the run the policy is exported (``training.benchmarl.policy.export_policy``) to
``export_dir`` or ``<experiment folder>/barswarm_policy``, ready for
``python -m training.compare --models DIR``. A bad barswarm task field is one
line on stderr, exit status 2.

The safety filter in the loop (``training.core.shield``, as in the other trainers): ``--shield``,
``--shield-penalty W`` and ``--shield-setting KEY=VALUE`` are the task options ``task.shield=true``,
``task.shield_penalty=W`` and ``task.shield_settings.KEY=VALUE`` (``shield_argv`` rewrites them);
the exported ``config.json`` records them under ``shield``.
"""

from __future__ import annotations

import sys
import warnings

# torch_geometric (imported by BenchMARL's models when it is installed) uses torch.jit.script, which torch
# warns about at import: not ours to fix, and it would turn a one-line CLI error into three lines
warnings.filterwarnings("ignore", message=r".*torch\.jit\.script.*", category=FutureWarning)
# TorchRL says it is tested with PettingZoo 1.24.3 once per sub-env (docs/torchrl-benchmarl.md: the tests pass
# with the PettingZoo that barswarm installs)
warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested", category=UserWarning)

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from .task import CONF_DIR, ENV_NAME  # noqa: E402

PROG = "barswarm-benchmarl"


def load_task(cfg: DictConfig, task_name: str):
    """The barswarm task of the composed config; ``ValueError``/``TypeError`` (one line) for a bad one."""
    from benchmarl.environments import task_config_registry

    if task_name.split("/")[0] != ENV_NAME or task_name not in task_config_registry:
        raise ValueError(f"task={task_name!r} is not a barswarm task: choose task={ENV_NAME}/<scenario>")
    task = task_config_registry[task_name].get_task(OmegaConf.to_container(cfg.task, resolve=True))
    task.env_config()  # validates every field
    return task


#: Model names of BenchMARL's configs -> the library each needs beyond the ``benchmarl`` extra, and its extra.
MODEL_LIBRARIES = {"gnn": ("torch_geometric", "gnn")}


def _model_names(model_cfg) -> list[str]:
    """The model names in a model config (a ``layers/...`` sequence has one per layer)."""
    if "layers" in model_cfg:
        return [name for layer in model_cfg["layers"].values() for name in _model_names(layer)]
    return [model_cfg.get("name")]


def check_model_libraries(cfg) -> None:
    """``ValueError`` (one line) naming the missing library when a model of ``cfg`` needs one not installed."""
    import importlib.util

    for key in ("model", "critic_model"):
        for name in _model_names(cfg[key]):
            library, extra = MODEL_LIBRARIES.get(name, (None, None))
            if library is not None and importlib.util.find_spec(library) is None:
                raise ValueError(
                    f"{key}: the {name!r} model needs {library}, which is not installed: "
                    f'pip install -e ".[{extra}]" (it caps torch below 2.16: docs/install.md)'
                )


def load_experiment(cfg: DictConfig, task, callbacks=()):
    """A BenchMARL ``Experiment`` from the composed config (BenchMARL's own loaders for all but the task)."""
    from benchmarl.experiment import Experiment
    from benchmarl.hydra_config import (
        load_algorithm_config_from_hydra,
        load_experiment_config_from_hydra,
        load_model_config_from_hydra,
    )

    return Experiment(
        task=task,
        algorithm_config=load_algorithm_config_from_hydra(cfg.algorithm),
        model_config=load_model_config_from_hydra(cfg.model),
        critic_model_config=load_model_config_from_hydra(cfg.critic_model),
        seed=cfg.seed,
        config=load_experiment_config_from_hydra(cfg.experiment),
        callbacks=list(callbacks),
    )


def run(cfg: DictConfig, task):
    """Train on ``task``, then export the policy; returns ``(experiment, export directory)``."""
    from pathlib import Path

    import torch

    from .policy import EXPORT_SUBDIR, export_policy
    from .task import SwarmMetricsCallback

    torch.set_num_threads(int(cfg.torch_threads))
    experiment = load_experiment(cfg, task, callbacks=[SwarmMetricsCallback()])
    experiment.run()
    out = Path(cfg.export_dir) if cfg.export_dir else Path(experiment.folder_name) / EXPORT_SUBDIR
    return experiment, export_policy(experiment, out)


# an absolute path: the same folder whether run as `python -m training.benchmarl_run` or as the console script
@hydra.main(version_base=None, config_path=str(CONF_DIR), config_name="config")
def hydra_experiment(cfg: DictConfig) -> None:
    """Hydra entry point (see the module docstring)."""
    task_name = HydraConfig.get().runtime.choices.task
    try:
        task = load_task(cfg, task_name)
        check_model_libraries(cfg)
    except (ValueError, TypeError) as exc:
        print(f"{PROG}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    experiment, out = run(cfg, task)
    print(
        f"{experiment.algorithm_name} on {task_name}: {experiment.total_frames} frames in "
        f"{experiment.total_time:.1f} s; policy exported to {out}"
    )


#: The trainers' shield options -> the task option each sets (``++``: added, or overridden if the YAML has it).
SHIELD_FLAGS = {"--shield-penalty": "++task.shield_penalty=", "--shield-setting": "++task.shield_settings."}


def shield_argv(argv: list[str]) -> list[str]:
    """``argv`` with ``--shield``, ``--shield-penalty W`` and ``--shield-setting K=V`` as hydra task overrides.

    ``ValueError`` (one line) for a flag without its value.
    """
    out, k = [], 0
    while k < len(argv):
        flag, sep, value = argv[k].partition("=")
        if argv[k] == "--shield":
            out.append("++task.shield=true")
        elif flag in SHIELD_FLAGS:
            if not sep:
                if k + 1 >= len(argv) or argv[k + 1].startswith("--"):
                    what = "W" if flag == "--shield-penalty" else "KEY=VALUE"
                    raise ValueError(f"{flag} needs a value: {flag} {what}")
                k, value = k + 1, argv[k + 1]
            if flag == "--shield-setting" and "=" not in value:
                raise ValueError(f"--shield-setting {value!r} is invalid: give KEY=VALUE")
            out.append(SHIELD_FLAGS[flag] + value)
        else:
            out.append(argv[k])
        k += 1
    return out


def main() -> None:
    """Console script ``barswarm-benchmarl``."""
    try:
        sys.argv[1:] = shield_argv(sys.argv[1:])
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    hydra_experiment()


if __name__ == "__main__":
    main()
