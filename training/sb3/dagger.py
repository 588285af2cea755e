"""DAgger: interactive imitation of the expert on the states the learner itself visits.

Round 0 is the behaviour-cloning warm start on the expert's demonstrations
(``training.sb3.imitation.collect_sized_demonstrations``). Each round ``k = 1 ... rounds`` then

1. rolls the current learner out (``collect_round``) on every training env (one per ``--sizes``
   size) and, unless ``crowd == 1``, on a crowded copy of each (``spawn_size * crowd``: the
   same bars on a smaller square, so that close and near-contact states come sooner); every bar
   executes the expert's action with probability ``beta_k = beta ** k`` and the learner's
   otherwise (the classic DAgger mixture, decaying to the pure learner), drawn per bar and step;
2. labels every visited (bar, step) observation with the expert's action on that observation
   (the expert is decentralised: a bar's action is a function of its own observation row,
   ``baselines.swarm_law``), through ``collect_demonstrations(..., behaviour=...)``; ``teacher``
   (``training.sb3.teacher``) labels with another observation-only policy instead;
3. aggregates the data of all rounds (round 0's demonstrations included) and behaviour-clones
   the model on all of it again (``warm_start_groups``: one group per round and env, each split
   into training and validation episodes on its own, smaller swarms padded to the common slot
   count), continuing from the current weights.

Learner rollouts use training env seeds: ``dagger_seed_base(seed)`` upward, in the
demonstrations' half-block of ``training.core.seeds`` (above the held-out seeds, below the PPO
rollouts' block), consecutive over rounds, envs and episodes.

``training.train --dagger-rounds K`` runs it after ``--bc-warmstart`` and before PPO and writes
``dagger.json`` (``DaggerReport``).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.seeds import TRAIN_SEED_BLOCK, demo_seed_base

#: Learner-rollout seeds of ``--seed s`` start this far above ``demo_seed_base(s)`` (the demonstrations' start).
DAGGER_SEED_OFFSET = TRAIN_SEED_BLOCK // 4
#: Seeds available to one run's learner rollouts: up to the next block (where ``train_seed_base(s)`` starts).
DAGGER_SEED_SPAN = TRAIN_SEED_BLOCK // 4


def dagger_seed_base(seed: int) -> int:
    """First env seed of the learner rollouts of training seed ``seed``."""
    return demo_seed_base(seed) + DAGGER_SEED_OFFSET


@dataclass(frozen=True)
class DaggerOptions:
    """The DAgger settings (``training.train``'s ``--dagger-*`` options take their defaults from here)."""

    #: DAgger rounds after the warm start (0: none).
    rounds: int = 0
    #: Learner episodes per round on every training env and on its crowded copy.
    episodes: int = 4
    #: Round k executes the expert's action with probability beta ** k per bar and step (0: the learner alone).
    beta: float = 0.5
    #: spawn_size factor of the crowded copy of every training env (1: no crowded rollouts).
    crowd: float = 0.5

    def check(self) -> None:
        """Raise ``TypeError`` (wrong type) or ``ValueError`` naming the field, the value and what is allowed."""
        for name, low in (("rounds", 0), ("episodes", 2)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"{name}={value!r} is invalid: must be an int")
            if value < low:
                extra = " (one episode of each env is held out for validation)" if name == "episodes" else ""
                raise ValueError(f"{name}={value!r} is invalid: must be >= {low}{extra}")
        for name, ok, allowed in (
            ("beta", lambda v: 0 <= v <= 1, "in [0, 1]"),
            ("crowd", lambda v: 0 < v <= 1, "in (0, 1]"),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{name}={value!r} is invalid: must be a number {allowed}")
            if not (math.isfinite(value) and ok(value)):
                raise ValueError(f"{name}={value!r} is invalid: must be {allowed}")

    def envs_per_round(self, n_configs: int) -> int:
        return n_configs * (1 if self.crowd == 1 else 2)

    def seeds_needed(self, n_configs: int) -> int:
        """Learner episodes (one env seed each) over all rounds."""
        return self.rounds * self.envs_per_round(n_configs) * self.episodes

    def beta_at(self, round_index: int) -> float:
        """Probability of the expert's action in round ``round_index`` >= 1."""
        return float(self.beta) ** round_index


def check_seed_span(options: DaggerOptions, n_configs: int) -> None:
    """The learner rollouts must fit in ``DAGGER_SEED_SPAN`` seeds; raises ``ValueError``."""
    needed = options.seeds_needed(n_configs)
    if needed > DAGGER_SEED_SPAN:
        raise ValueError(
            f"rounds={options.rounds} is invalid with episodes={options.episodes}: {needed} learner episodes over "
            f"{options.envs_per_round(n_configs)} envs per round exceed the {DAGGER_SEED_SPAN} seeds of the run's block"
        )


def crowded_config(config, crowd: float):
    """``config`` with its spawn square scaled by ``crowd`` (the same bars, closer together)."""
    from barswarm_env import make_config

    return make_config(**{**config.to_dict(), "spawn_size": config.spawn_size * crowd})


def rollout_configs(configs: list, options: DaggerOptions) -> list:
    """The envs of one round: every training env, then (``crowd < 1``) its crowded copy."""
    if options.crowd == 1:
        return list(configs)
    return [*configs, *(crowded_config(c, options.crowd) for c in configs)]


def learner_actor(model):
    """The model's deterministic action on stacked raw observations (padded to its slot count, normalised as in RL)."""
    from .mixed_sizes import pad_slots

    normalizer = model.get_vec_normalize_env()
    width = model.observation_space.shape[0]

    def act(obs: np.ndarray) -> np.ndarray:
        x = pad_slots(np.asarray(obs, dtype=np.float32), width)
        if normalizer is not None and normalizer.norm_obs:
            x = normalizer.normalize_obs(x)
        actions, _ = model.policy.predict(np.asarray(x, dtype=np.float32), deterministic=True)
        return actions

    return act


@dataclass
class MixedBehaviour:
    """Executed actions of a DAgger rollout: per bar and step the expert's label with probability ``beta``, else the
    learner's; remembers what it executed (``executed``: one (agents, action size) array per step, ``by_expert``)."""

    actor: object  # stacked observations -> actions (``learner_actor``)
    beta: float
    executed: list = field(default_factory=list)
    by_expert: list = field(default_factory=list)

    def __call__(self, obs: np.ndarray, label: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        expert = rng.random(len(obs)) < self.beta
        action = label if expert.all() else np.where(expert[:, None], label, self.actor(obs))
        self.executed.append(np.asarray(action, dtype=np.float32))
        self.by_expert.append(expert)
        return action


@dataclass
class Visits:
    """The expert-labelled states of one env's learner rollouts, and what was executed in them."""

    group: object  # ``imitation.DemoGroup``: observations and the expert's labels, rows (episode, step, agent)
    executed: np.ndarray  # (rows, action size) float32: the action executed in each row's state
    by_expert: np.ndarray  # (rows,) bool: the executed action was the expert's


def collect_visits(
    config, actor, beta: float, episodes: int, seed: int, max_rows: int = 0, barrier=None, teacher=None
) -> Visits:
    """``episodes`` rollouts of the ``beta``-mixture of the expert and ``actor`` from seeds ``seed ...``, labelled;
    ``max_rows > 0`` keeps at most that many rows of every episode (``Demonstrations.thin_mask``); a mapping
    size -> cap (``imitation.episode_rows``) thins the config's size to its cap, other sizes not at all; ``barrier``
    (a ``barrier_loss.BarrierLoss``, active) records each row's barrier conditions at the expert's label; ``teacher``
    (``training.sb3.teacher.Teacher``; None: the scenario's expert) gives the labels and the mixture's expert
    actions."""
    from .imitation import DemoGroup, collect_demonstrations, episode_rows

    behaviour = MixedBehaviour(actor, beta)
    demos = collect_demonstrations(config, episodes, seed, behaviour=behaviour, barrier=barrier, teacher=teacher)
    cap = episode_rows(max_rows, config.n_bars)
    keep = demos.thin_mask(cap)
    return Visits(
        DemoGroup(demos._subset(keep, demos.seeds), config.n_bars, config.max_cycles),
        np.concatenate(behaviour.executed)[keep],
        np.concatenate(behaviour.by_expert)[keep],
    )


def collect_round(
    model,
    configs: list,
    options: DaggerOptions,
    round_index: int,
    seed: int,
    max_rows: int = 0,
    barrier=None,
    teacher=None,
) -> list[Visits]:
    """Round ``round_index``'s labelled learner rollouts on every env of ``rollout_configs``, seeds from ``seed``."""
    actor, beta = learner_actor(model), options.beta_at(round_index)
    return [
        collect_visits(c, actor, beta, options.episodes, seed + g * options.episodes, max_rows, barrier, teacher)
        for g, c in enumerate(rollout_configs(configs, options))
    ]


@dataclass
class DaggerReport:
    """Per-round dataset sizes and behaviour-cloning losses (``rounds[k]`` is round k + 1)."""

    options: dict
    seeds: list[int] | None = None  # [first, last] env seed of the learner rollouts
    rounds: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def run_dagger(
    model,
    demo_groups: list,
    configs: list,
    options: DaggerOptions,
    first_seed: int,
    max_rows: int = 0,
    teacher=None,
    **bc,
) -> tuple:
    """``options.rounds`` DAgger rounds on ``model`` after a warm start on ``demo_groups`` (round 0).

    ``configs``: the training envs (one per size); ``first_seed``: the first learner-rollout seed
    (``dagger_seed_base``); ``max_rows``: rows kept per learner episode (0: all; ``Demonstrations.thin``), or a
    mapping size -> cap (``imitation.episode_rows``: the crowded copies share their size's cap); ``teacher``
    (``training.sb3.teacher.Teacher``; None: the scenario's expert) labels the visited states;
    ``bc``: keywords of ``warm_start_groups`` (epochs, value epochs, seed, near, barrier: the learner's visits
    record the barrier conditions when ``barrier`` is active).
    Returns (``DaggerReport``, the aggregate: a list of ``DemoGroup``, round 0's first).
    """
    from .imitation import warm_start_groups

    options.check()
    check_seed_span(options, len(configs))
    aggregate = list(demo_groups)
    report = DaggerReport(options=asdict(options))
    per_round = options.envs_per_round(len(configs)) * options.episodes
    for k in range(1, options.rounds + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        round_seed = first_seed + (k - 1) * per_round
        visits = collect_round(model, configs, options, k, round_seed, max_rows, bc.get("barrier"), teacher)
        t1, c1 = time.perf_counter(), time.process_time()
        aggregate += [v.group for v in visits]
        fit = warm_start_groups(model, aggregate, **bc)
        t2, c2 = time.perf_counter(), time.process_time()
        executed = np.concatenate([v.by_expert for v in visits])
        report.rounds.append({
            "round": k,
            "beta": options.beta_at(k),
            "seeds": [round_seed, round_seed + per_round - 1],
            "new_samples": int(sum(len(v.group.demos) for v in visits)),
            "total_samples": int(sum(len(g.demos) for g in aggregate)),
            "expert_share": float(executed.mean()),
            **{key: getattr(fit, key) for key in ("val_samples", "val_loss_before", "val_loss_after",
                                                  "train_loss_after")},
            # with the barrier loss: its mean per validation row before and after the re-fit (without the weight)
            **({key: getattr(fit, key) for key in ("val_barrier_before", "val_barrier_after")}
               if fit.val_barrier_before is not None else {}),
            "seconds": round(t2 - t0, 1),
            # where the round's time went: learner rollouts with the expert's labels, then the re-fit (wall and CPU)
            "rollout_seconds": round(t1 - t0, 1),
            "fit_seconds": round(t2 - t1, 1),
            "rollout_cpu_seconds": round(c1 - c0, 1),
            "fit_cpu_seconds": round(c2 - c1, 1),
        })  # fmt: skip
    if options.rounds:
        report.seeds = [first_seed, first_seed + options.rounds * per_round - 1]
    return report, aggregate
