"""What an SB3 training job is built from: the algorithm's keyword arguments and the vectorised env.

``algo_kwargs`` maps ``TrainArgs`` to PPO/SAC settings (and their ``config.json`` record;
``--policy set`` adds the set extractor, ``training.sb3.set_policy``, and ``--set-gate`` its gate, built
by ``policy_class``, ``training.sb3.gate``); ``make_vec_env`` builds the
parameter-sharing VecEnv (native, SuperSuit, or with ``--sizes`` one group per swarm size,
``training.sb3.mixed_sizes``) with the action cost; ``rollout_seed_range`` reads back the env
seeds a native VecEnv used. ``observation_record`` and ``set_policy_records`` are the
``config.json`` entries ``load_policy`` rebuilds a set-policy run from.
"""

from __future__ import annotations

from ..core import run_plan
from .train_args import TrainArgs, env_kwargs, shield_options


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
    if args.policy == "set":
        from .set_policy import set_policy_kwargs

        extra = set_policy_kwargs(
            own_block_size(args),
            args.set_embed,
            args.set_pool,
            *pair_settings(args),
            env_scenario_blocks(args),
            args.set_near_slots,
        )
        if args.set_gate:
            extra["gate"] = gate_record(args)
        if for_json:
            extra["features_extractor_class"] = extra["features_extractor_class"].__name__
        policy_kwargs.update(extra)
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
    elif args.sizes:
        from .mixed_sizes import MixedSizeVecEnv

        venv = MixedSizeVecEnv(config, args.sizes, n_envs=args.n_envs, seed=seed, size_reward=args.size_reward)
    else:
        shield = shield_options(args)
        venv = BarSwarmVecEnv(n_envs=args.n_envs, seed=seed, n_workers=args.n_workers, shield=shield, config=config)
        venv.seed(seed, first_episode=first_episode)
    return ActionCost(venv, args.action_cost) if args.action_cost > 0 else venv


def own_block_size(args: TrainArgs) -> int:
    """Entries of the own block (velocity, half length; more for the unicycle) in the env of ``args``."""
    from barswarm_env import barswarm_v0, make_config

    return int(barswarm_v0.parallel_env(config=make_config(**env_kwargs(args))).unwrapped.obs_layout.own_size)


def env_scenario_blocks(args: TrainArgs) -> list[list]:
    """``[[name, width], ...]`` of the scenario's blocks after the neighbour slots in the env of ``args`` (orchard)."""
    from barswarm_env import barswarm_v0, make_config

    from ..core.layout import scenario_blocks

    env = barswarm_v0.parallel_env(config=make_config(**env_kwargs(args)))
    return [[name, width] for name, width in scenario_blocks(env).items()]


def policy_class(args: TrainArgs):
    """What the SB3 algorithm is built with: ``"MlpPolicy"``, or ``GatedSetPolicy`` with ``--set-gate``."""
    if not args.set_gate:
        return "MlpPolicy"
    from .gate import GatedSetPolicy

    return GatedSetPolicy


def gate_record(args: TrainArgs) -> dict:
    """``--set-gate``'s ``gate`` record (``training.sb3.gate.gate_settings``) for the env of ``args``."""
    from barswarm_env import make_config

    from .gate import gate_settings

    return gate_settings(make_config(**env_kwargs(args)))


def pair_settings(args: TrainArgs) -> tuple[list[str], float | None]:
    """``--set-pair`` and the env's ``contact_radius`` the features subtract (None without pair features)."""
    if not args.set_pair:
        return [], None
    from barswarm_env import make_config

    return list(args.set_pair), float(make_config(**env_kwargs(args)).contact_radius)


def observation_record(space, config, policy: str = "mlp") -> dict:
    """What ``load_policy`` checks an env against (``training.core.run_plan.observation_record``).

    For ``policy="set"`` the size and slot count are the VecEnv's (with --sizes: padded to the
    largest swarm) and the record adds the slot size and slot fields (``training.core.layout.slot_record``).
    """
    record = run_plan.observation_record(config)
    if policy != "set":
        return record
    from barswarm_env.observations import NEIGHBOR

    from ..core.layout import slot_record

    size = int(space.shape[0])
    tail = sum(record.get("scenario_blocks", {}).values())  # the orchard's blocks after the slots
    record.update(size=size, n_slots=(size - record["own_size"] - tail) // NEIGHBOR.size, **slot_record())
    return record


def set_policy_records(args: TrainArgs) -> dict:
    """config.json entries of --policy: ``policy`` (what load_policy rebuilds) and, for set, the trained sizes."""
    if args.policy != "set":
        return {"policy": {"kind": "mlp"}}
    record = {
        "kind": "set",
        "own_size": own_block_size(args),
        "embed": list(args.set_embed),
        "pooling": list(args.set_pool),
    }
    if args.set_pair:
        record["pair_features"], record["contact_radius"] = pair_settings(args)
    if args.set_gate:
        record["gate"] = gate_record(args)
    if args.set_near_slots is not None:
        record["near_slots"] = args.set_near_slots
    return {"policy": record, "sizes": list(args.sizes)}


def shield_record(args: TrainArgs) -> dict | None:
    """config.json ``shield``: the filter's settings and penalty the run trained with (None: without the filter)."""
    shield = shield_options(args)
    return None if shield is None else shield.record()


def rollout_seed_range(venv) -> list[int] | None:
    used = getattr(venv.unwrapped, "seeds_used", None)
    return list(used) if used else None
