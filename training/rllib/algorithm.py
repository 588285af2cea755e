"""The RLlib PPO algorithm of the trainer: env registration, shared policy, hyperparameters, seeds.

Every bar maps to the one RLModule ``shared`` (parameter sharing, as in the SB3 path); the
env is registered with Ray as ``barswarm_v0``. Ray is imported inside the functions, so
that the command line and its errors do not load it.
"""

from __future__ import annotations

from ..core.seeds import first_episode_range, rllib_n_slots, segment_base
from ..core.shield import RECORD_KEY
from .args import RLlibArgs, RLlibTrainError, shield_options

#: Name of the env in Ray's registry, and the id of the RLModule every bar maps to.
ENV_NAME = "barswarm_v0"

POLICY_ID = "shared"


def register() -> None:
    """Register ``barswarm_v0`` with Ray (idempotent; env runners resolve it by name)."""
    from ray.tune.registry import register_env

    from .env import make_env

    register_env(ENV_NAME, make_env)


def shared_policy(agent_id, episode=None, **kwargs) -> str:
    """Policy mapping: every bar acts with the one shared RLModule."""
    return POLICY_ID


def hyperparameters(args: RLlibArgs) -> dict:
    """PPO settings as handed to ``PPOConfig.training`` (plus the model), recorded in config.json."""
    return {
        "train_batch_size_per_learner": args.train_batch_size,
        "minibatch_size": args.minibatch_size,
        "num_epochs": args.num_epochs,
        "lr": args.lr,
        "gamma": args.gamma,
        "lambda_": args.gae_lambda,
        "clip_param": args.clip_param,
        "entropy_coeff": args.entropy_coeff,
        "model": {"fcnet_hiddens": list(args.hiddens), "fcnet_activation": "tanh", "vf_share_layers": False},
    }


def segment_seed(args: RLlibArgs, saved: dict | None = None) -> int:
    """First env seed of a run segment (RLlib's ``config.seed``), ``training.core.seeds.segment_base``.

    ``saved``: for a resume, the run's config.json, whose ``training_seeds["rollouts"]`` are the ranges used.
    """
    rollouts = None if saved is None else saved.get("training_seeds", {}).get("rollouts", [])
    return segment_base(args.seed, rollouts)


def first_seeds(args: RLlibArgs, base: int) -> list[int]:
    """Seed range [first, last] of the first episode of every sampling sub-env (a segment's range when it starts)."""
    return first_episode_range(base, rllib_n_slots(args.num_env_runners, args.num_envs_per_env_runner))


def env_config(args: RLlibArgs, config) -> dict:
    """What every env runner builds its env from (``training.rllib.env.make_env``): the config, and the shield."""
    shield = shield_options(args)
    return config.to_dict() if shield is None else {**config.to_dict(), RECORD_KEY: shield.record()}


def ppo_config(args: RLlibArgs, config, num_env_runners: int | None = None, seed: int | None = None):
    """The ``PPOConfig``: barswarm env, one shared RLModule, swarm-metric callback, seeds (``segment_seed``)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from .callbacks import SwarmMetricsCallback

    hp = hyperparameters(args)
    model = hp.pop("model")
    runners = args.num_env_runners if num_env_runners is None else num_env_runners
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config(args, config))
        .env_runners(num_env_runners=runners, num_envs_per_env_runner=args.num_envs_per_env_runner)
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=shared_policy)
        .rl_module(model_config=DefaultModelConfig(**model))
        .training(**hp)
        .callbacks(SwarmMetricsCallback)
        .reporting(metrics_num_episodes_for_smoothing=args.metrics_window)
        .debugging(seed=segment_seed(args) if seed is None else seed, log_level="ERROR")
    )


def build_algorithm(args: RLlibArgs, config, num_env_runners: int | None = None, seed: int | None = None):
    """Register the env and build the PPO algorithm (Ray must be initialised); ``seed``: ``segment_seed``."""
    import torch

    torch.set_num_threads(args.torch_threads)
    register()
    ppo = ppo_config(args, config, num_env_runners, seed)
    try:
        ppo.validate()
    except ValueError as exc:  # RLlib's own checks of the settings: one line
        raise RLlibTrainError(f"RLlib refuses the settings: {str(exc).splitlines()[0]}") from None
    return ppo.build_algo() if hasattr(ppo, "build_algo") else ppo.build()  # build_algo: Ray >= 2.42
