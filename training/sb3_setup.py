"""What an SB3 training job is built from: the algorithm's keyword arguments and the vectorised env.

``algo_kwargs`` maps ``TrainArgs`` to PPO/SAC settings (and their ``config.json`` record);
``make_vec_env`` builds the parameter-sharing VecEnv (native or SuperSuit) with the action
cost; ``rollout_seed_range`` reads back the env seeds a native VecEnv used.
"""

from __future__ import annotations

from .train_args import TrainArgs


class LinearSchedule:
    """SB3 learning-rate schedule ``initial * progress_remaining`` (picklable, unlike a lambda)."""

    def __init__(self, initial: float):
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * progress_remaining

    def __repr__(self) -> str:
        return f"linear({self.initial})"


def algo_kwargs(args: TrainArgs, for_json: bool = False) -> dict:
    """The keyword arguments handed to the SB3 algorithm (``for_json``: as recorded in config.json)."""
    policy_kwargs = {"net_arch": list(args.net_arch), "log_std_init": args.log_std_init}
    lr = args.learning_rate
    if args.lr_schedule == "linear":
        lr = repr(LinearSchedule(lr)) if for_json else LinearSchedule(lr)
    if args.algo == "ppo":
        return {
            "learning_rate": lr,
            "n_steps": args.n_steps,
            "batch_size": args.batch_size,
            "n_epochs": args.n_epochs,
            "gamma": args.gamma,
            "gae_lambda": args.gae_lambda,
            "clip_range": args.clip_range,
            "ent_coef": args.ent_coef,
            "vf_coef": args.vf_coef,
            "max_grad_norm": args.max_grad_norm,
            "target_kl": args.target_kl,
            "policy_kwargs": policy_kwargs,
        }
    return {
        "learning_rate": lr,
        "buffer_size": args.buffer_size,
        "learning_starts": args.learning_starts,
        "batch_size": args.batch_size,
        "tau": args.tau,
        "gamma": args.gamma,
        "train_freq": args.train_freq,
        "gradient_steps": args.gradient_steps,
        "policy_kwargs": policy_kwargs,
    }


def make_vec_env(args: TrainArgs, config, seed: int, first_episode: int = 0):
    from .vec_env import ActionCost, BarSwarmVecEnv, make_supersuit_vec_env

    if args.vec_env == "supersuit":
        venv = make_supersuit_vec_env(args.n_envs, seed=seed, config=config)
    else:
        venv = BarSwarmVecEnv(n_envs=args.n_envs, seed=seed, n_workers=args.n_workers, config=config)
        venv.seed(seed, first_episode=first_episode)
    return ActionCost(venv, args.action_cost) if args.action_cost > 0 else venv


def rollout_seed_range(venv) -> list[int] | None:
    used = getattr(venv.unwrapped, "seeds_used", None)
    return list(used) if used else None
