"""Expert demonstrations and behaviour cloning of SB3's policy network (warm start for PPO).

``collect_demonstrations`` rolls the scenario's expert (``make_policy("expert")``: the paper's
law, or the orchard expert on an orchard) out on training seeds and records, for every agent
and step, its observation, the expert's action and the reward (another teacher, e.g. the expert wearing
the safety filter, labels instead with ``teacher=``: ``training.sb3.teacher``). With ``noise > 0`` the
*executed* action is the expert's plus Gaussian noise while the label stays the clean expert action
(DART-style), which shows the network states slightly off the expert's path.

``behaviour_clone`` fits the deterministic action of the policy (the Gaussian
mean for PPO, the squashed mean for SAC) to the expert's action by mean squared
error, on observations normalised as during RL, and reports the validation MSE
on held-out episodes before and after. ``pretrain_value`` fits PPO's critic to
the demonstrations' discounted returns so that the first PPO updates do not
start from a random value function. ``warm_start`` does all of it on a model;
``warm_start_groups`` on demonstrations from several swarm sizes at once
(``collect_sized_demonstrations``, for ``training.train --sizes``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from barswarm_env import barswarm_v0

from .barrier_loss import BarrierLoss, barrier_penalty, barrier_rows, check_embodiment, no_conditions
from .mixed_sizes import pad_slots
from .near_contact import NearContactWeight, min_clearance
from .teacher import Teacher


@dataclass
class Demonstrations:
    """Stacked expert data, one row per (episode, step, agent)."""

    obs: np.ndarray  # (S, obs_size) float32, raw (unnormalised)
    actions: np.ndarray  # (S, 3) bars, (S, 4) unicycles, float32: the expert's clean action (the label)
    rewards: np.ndarray  # (S,) float32, reward after the executed action
    episode: np.ndarray  # (S,) int, index of the episode (0 ... episodes - 1)
    seeds: list[int]  # reset seed of every episode
    #: (S,) float32: each row's smallest clearance to a present neighbour (``near_contact.min_clearance``; None:
    #: not recorded), for ``NearContactWeight``
    min_clearance: np.ndarray | None = None
    #: (S, M, 3) and (S, M) float32: each row's M barrier conditions g . a >= b nearest to binding at its label
    #: (``barrier_loss.barrier_rows``; None: not recorded), for ``BarrierLoss``
    barrier_g: np.ndarray | None = None
    barrier_b: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.obs)

    def split(self, val_fraction: float) -> tuple[Demonstrations, Demonstrations]:
        """(train, validation) by whole episodes: the last ``val_fraction`` of them (at least one) validate."""
        n = len(self.seeds)
        n_val = max(1, int(round(val_fraction * n))) if n > 1 else 0
        cut = n - n_val
        return self._subset(self.episode < cut, self.seeds[:cut]), self._subset(self.episode >= cut, self.seeds[cut:])

    def _subset(self, mask: np.ndarray, seeds: list[int]) -> Demonstrations:
        clearance, g, b = (None if x is None else x[mask] for x in (self.min_clearance, self.barrier_g, self.barrier_b))
        return Demonstrations(
            self.obs[mask], self.actions[mask], self.rewards[mask], self.episode[mask], seeds, clearance, g, b
        )

    def thin_mask(self, max_rows: int) -> np.ndarray:
        """Rows kept by ``thin(max_rows)``: in every episode at most ``max_rows`` of its (step, agent) rows, drawn
        uniformly without replacement by a generator seeded with the episode's reset seed (0: every row)."""
        if isinstance(max_rows, bool) or not isinstance(max_rows, (int, np.integer)):
            raise TypeError(f"max_rows={max_rows!r} is invalid: must be an int")
        if max_rows < 0:
            raise ValueError(f"max_rows={max_rows!r} is invalid: must be >= 0 (0: every row)")
        keep = np.ones(len(self), dtype=bool)
        if max_rows == 0:
            return keep
        for e, seed in enumerate(self.seeds):
            rows = np.flatnonzero(self.episode == e)
            if len(rows) > max_rows:
                keep[rows] = False
                keep[np.random.default_rng(seed).choice(rows, max_rows, replace=False)] = True
        return keep

    def thin(self, max_rows: int) -> Demonstrations:
        """At most ``max_rows`` rows of every episode (``thin_mask``), in their order; the episodes and seeds stay."""
        return self._subset(self.thin_mask(max_rows), self.seeds)


def episode_rows(max_rows, n_bars: int):
    """The row cap of one episode with ``n_bars`` bars: ``max_rows`` itself (one cap for every size), or, for a
    per-size budget (a mapping size -> cap, ``training.train --bc-size-rows``), its cap for ``n_bars`` (0, every row,
    for a size it does not name). ``Demonstrations.thin_mask`` checks the cap."""
    return max_rows.get(n_bars, 0) if isinstance(max_rows, Mapping) else max_rows


def dart_behaviour(noise: float):
    """``collect_demonstrations``' executed-action rule: the expert's label, plus Gaussian noise if ``noise > 0``."""

    def executed(obs: np.ndarray, label: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return label if noise <= 0 else np.clip(label + noise * rng.standard_normal(label.shape), -1, 1)

    return executed


def collect_demonstrations(
    config,
    episodes: int,
    seed: int,
    noise: float = 0.0,
    behaviour=None,
    barrier: BarrierLoss | None = None,
    teacher: Teacher | None = None,
) -> Demonstrations:
    """Expert-labelled rollouts from ``reset(seed=seed + e)``, ``e < episodes``, on the env of ``config``.

    ``teacher`` (``training.sb3.teacher.Teacher``; None: the scenario's expert) gives the labels: its policy, built
    on its own env, on every step's observations of the rollout env.

    ``barrier`` (active: weight > 0) also records every row's barrier conditions at its label
    (``barrier_loss.barrier_rows``, the env's own ``SafetyFilter``, all bars of a step at once); for a size that
    ``barrier.sizes`` leaves out, rows without conditions (``barrier_loss.no_conditions``).

    ``behaviour(obs, labels, rng) -> executed`` chooses the executed actions from the stacked
    observations (agents, obs size), the expert's labels and the rollout's generator; default:
    ``dart_behaviour(noise)``. ``training.sb3.dagger`` passes one that mixes in the learner.
    """
    behaviour = dart_behaviour(noise) if behaviour is None else behaviour
    env = barswarm_v0.parallel_env(config=config)
    expert = (Teacher() if teacher is None else teacher).build(config)  # default: the scenario's expert
    agents = list(env.possible_agents)
    rng = np.random.default_rng(seed)
    record_barrier = barrier is not None and barrier.active
    compute_barrier = record_barrier and barrier.applies_to(config.n_bars)
    if compute_barrier:
        from baselines.safety.filter import SafetyFilter

        check_embodiment(config)
        safety_filter = SafetyFilter(env)
    obs_rows, act_rows, rew_rows, ep_rows, g_rows, b_rows = [], [], [], [], [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        while env.agents:
            stacked = np.stack([obs[a] for a in agents])
            expert_actions = expert(obs)
            label = np.stack([expert_actions[a] for a in agents])
            executed = np.asarray(behaviour(stacked, label, rng), dtype=np.float32)
            obs, rewards, *_ = env.step(dict(zip(agents, executed.astype(np.float32))))
            obs_rows.append(stacked)
            act_rows.append(label)
            rew_rows.append([rewards[a] for a in agents])
            ep_rows.append(np.full(len(agents), e))
            if compute_barrier:
                g, b = barrier_rows(safety_filter, stacked, label, barrier.constraints, barrier.relative)
            elif record_barrier:
                g, b = no_conditions(len(agents), barrier.constraints)
            if record_barrier:
                g_rows.append(g)
                b_rows.append(b)
    layout = env.unwrapped.obs_layout
    env.close()
    obs = np.concatenate(obs_rows).astype(np.float32)
    return Demonstrations(
        obs,
        np.concatenate(act_rows).astype(np.float32),
        np.concatenate(rew_rows).astype(np.float32).ravel(),
        np.concatenate(ep_rows),
        [seed + e for e in range(episodes)],
        min_clearance(obs, layout, config.contact_radius),
        np.concatenate(g_rows) if record_barrier else None,
        np.concatenate(b_rows) if record_barrier else None,
    )


@dataclass
class BCReport:
    """Behaviour-cloning result (losses are the MSE of the deterministic action, per component)."""

    train_samples: int
    val_samples: int
    epochs: int
    val_loss_before: float
    val_loss_after: float
    train_loss_after: float
    value_loss_before: float | None = None
    value_loss_after: float | None = None
    #: with the barrier loss: its mean per validation row (``barrier_loss.barrier_penalty``, without the weight)
    val_barrier_before: float | None = None
    val_barrier_after: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def _torch():
    import torch

    return torch


def _deterministic_action(policy, obs):
    """The differentiable deterministic action of an SB3 policy (PPO: Gaussian mean; SAC: tanh of it)."""
    return policy._predict(obs, deterministic=True)


def action_mse(policy, obs: np.ndarray, actions: np.ndarray, batch_size: int = 8192) -> float:
    """MSE between the policy's deterministic action and ``actions`` on (normalised) ``obs``."""
    torch = _torch()
    total, n = 0.0, len(obs)
    with torch.no_grad():
        for k in range(0, n, batch_size):
            o = torch.as_tensor(obs[k : k + batch_size], device=policy.device)
            a = torch.as_tensor(actions[k : k + batch_size], device=policy.device)
            total += float(((_deterministic_action(policy, o) - a) ** 2).mean(dim=1).sum())
    return total / max(n, 1)


def barrier_mean(policy, obs: np.ndarray, g: np.ndarray, b: np.ndarray, margin: float, batch_size: int = 8192):
    """Mean over rows of ``barrier_loss.barrier_penalty`` of the policy's deterministic action on (normalised) obs."""
    torch = _torch()
    total, n = 0.0, len(obs)
    with torch.no_grad():
        for k in range(0, n, batch_size):
            o, g_k, b_k = (torch.as_tensor(x[k : k + batch_size], device=policy.device) for x in (obs, g, b))
            total += float(barrier_penalty(_deterministic_action(policy, o), g_k, b_k, margin).sum())
    return total / max(n, 1)


def behaviour_clone(
    policy,
    train_obs: np.ndarray,
    train_actions: np.ndarray,
    val_obs: np.ndarray,
    val_actions: np.ndarray,
    epochs: int = 20,
    batch_size: int = 512,
    learning_rate: float = 1e-3,
    seed: int = 0,
    train_weights: np.ndarray | None = None,
    barrier: BarrierLoss | None = None,
    train_barrier: tuple | None = None,
    val_barrier: tuple | None = None,
) -> BCReport:
    """Fit the policy's deterministic action to the expert's by MSE (Adam); report validation MSE.

    ``train_weights`` (rows,): each training row's weight in the loss, per minibatch sum(w e) / sum(w) with e the
    row's MSE (``near_contact.NearContactWeight``); None: the plain mean. The reported losses are unweighted.
    ``barrier`` (active: weight > 0) adds ``barrier.weight`` times the minibatch mean of ``barrier_penalty`` on
    ``train_barrier`` = (g, b) of the training rows; ``val_barrier`` = (g, b) of the validation rows is reported."""
    torch = _torch()
    gen = torch.Generator().manual_seed(seed)
    params = list(policy.actor.parameters()) if hasattr(policy, "actor") else list(policy.parameters())
    optimizer = torch.optim.Adam(params, lr=learning_rate)
    obs_t = torch.as_tensor(train_obs, device=policy.device)
    act_t = torch.as_tensor(train_actions, device=policy.device)
    w_t = None if train_weights is None else torch.as_tensor(train_weights, dtype=torch.float32, device=policy.device)
    hinge = barrier is not None and barrier.active
    if hinge:
        g_t, b_t = (torch.as_tensor(x, dtype=torch.float32, device=policy.device) for x in train_barrier)
        barrier_before = barrier_mean(policy, val_obs, *val_barrier, barrier.margin)
    before = action_mse(policy, val_obs, val_actions)
    policy.set_training_mode(True)
    for _ in range(epochs):
        order = torch.randperm(len(obs_t), generator=gen)
        for k in range(0, len(order), batch_size):
            idx = order[k : k + batch_size]
            action = _deterministic_action(policy, obs_t[idx])
            err = ((action - act_t[idx]) ** 2).mean(dim=1)
            loss = err.mean() if w_t is None else (w_t[idx] * err).sum() / w_t[idx].sum()
            if hinge:
                loss = loss + barrier.weight * barrier_penalty(action, g_t[idx], b_t[idx], barrier.margin).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    policy.set_training_mode(False)
    return BCReport(
        train_samples=len(train_obs),
        val_samples=len(val_obs),
        epochs=epochs,
        val_loss_before=before,
        val_loss_after=action_mse(policy, val_obs, val_actions),
        train_loss_after=action_mse(policy, train_obs, train_actions),
        val_barrier_before=barrier_before if hinge else None,
        val_barrier_after=barrier_mean(policy, val_obs, *val_barrier, barrier.margin) if hinge else None,
    )


def stacked_conditions(demos: list[Demonstrations]) -> tuple[np.ndarray, np.ndarray]:
    """(g, b) of every row of ``demos`` in order (their recorded barrier conditions)."""
    return np.concatenate([d.barrier_g for d in demos]), np.concatenate([d.barrier_b for d in demos])


def discounted_returns(rewards: np.ndarray, n_agents: int, steps: int, gamma: float) -> np.ndarray:
    """Per-row discounted return to the episode's end, rows ordered (episode, step, agent)."""
    r = rewards.reshape(-1, steps, n_agents)
    out = np.zeros_like(r, dtype=np.float64)
    acc = np.zeros((r.shape[0], n_agents))
    for t in range(steps - 1, -1, -1):
        acc = r[:, t] + gamma * acc
        out[:, t] = acc
    return out.reshape(-1)


def running_returns(rewards: np.ndarray, n_agents: int, steps: int, gamma: float) -> np.ndarray:
    """The running discounted sums VecNormalize tracks for reward scaling (ret = gamma * ret + r)."""
    r = rewards.reshape(-1, steps, n_agents)
    out = np.zeros_like(r, dtype=np.float64)
    acc = np.zeros((r.shape[0], n_agents))
    for t in range(steps):
        acc = gamma * acc + r[:, t]
        out[:, t] = acc
    return out.reshape(-1)


def pretrain_value(policy, obs: np.ndarray, returns: np.ndarray, epochs: int, batch_size: int, learning_rate: float):
    """Fit an ActorCriticPolicy's value head (and its own trunk) to ``returns``; (loss before, after)."""
    torch = _torch()
    obs_t = torch.as_tensor(obs, device=policy.device)
    ret_t = torch.as_tensor(returns, dtype=torch.float32, device=policy.device)
    params = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())
    optimizer = torch.optim.Adam(params, lr=learning_rate)

    def loss_all():
        with torch.no_grad():
            return float(((policy.predict_values(obs_t).flatten() - ret_t) ** 2).mean())

    before = loss_all()
    gen = torch.Generator().manual_seed(0)
    for _ in range(epochs):
        order = torch.randperm(len(obs_t), generator=gen)
        for k in range(0, len(order), batch_size):
            idx = order[k : k + batch_size]
            loss = ((policy.predict_values(obs_t[idx]).flatten() - ret_t[idx]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    return before, loss_all()


@dataclass
class DemoGroup:
    """Demonstrations from one swarm size: rows in (episode, step, agent) order, full-length episodes
    (every row of them, unless thinned: ``Demonstrations.thin``)."""

    demos: Demonstrations
    n_agents: int
    max_cycles: int

    @property
    def whole_episodes(self) -> bool:
        """Every (step, agent) row of its episodes is there (not thinned): their discounted returns can be computed."""
        return len(self.demos) == len(self.demos.seeds) * self.n_agents * self.max_cycles


def collect_sized_demonstrations(
    configs,
    episodes: int,
    seed: int,
    noise: float = 0.0,
    max_rows: int = 0,
    barrier: BarrierLoss | None = None,
    teacher: Teacher | None = None,
) -> list[DemoGroup]:
    """One ``DemoGroup`` per config (e.g. one per swarm size): ``episodes`` each, seeds consecutive over all.

    ``max_rows > 0`` keeps at most that many (step, agent) rows of every episode (``Demonstrations.thin``): a
    100-bar episode has 100 times an episode's steps in rows, most of them alike. A mapping size -> cap thins
    only the sizes it names, each to its own cap (``episode_rows``). ``barrier``, ``teacher``:
    ``collect_demonstrations``'.
    """
    return [
        DemoGroup(demos.thin(episode_rows(max_rows, c.n_bars)), c.n_bars, c.max_cycles)
        for g, c in enumerate(configs)
        for demos in [collect_demonstrations(c, episodes, seed + g * episodes, noise, barrier=barrier, teacher=teacher)]
    ]


def warm_start(model, demos: Demonstrations, n_agents: int, max_cycles: int, **options) -> BCReport:
    """``warm_start_groups`` on demonstrations from one swarm size (``options`` are its keywords)."""
    return warm_start_groups(model, [DemoGroup(demos, n_agents, max_cycles)], **options)


def warm_start_groups(
    model,
    groups: list[DemoGroup],
    epochs: int = 20,
    batch_size: int = 512,
    learning_rate: float = 1e-3,
    val_fraction: float = 0.2,
    value_epochs: int = 5,
    seed: int = 0,
    near: NearContactWeight | None = None,
    barrier: BarrierLoss | None = None,
) -> BCReport:
    """Behaviour-clone ``model``'s policy on every group's demonstrations (and a PPO critic on their returns).

    ``near`` (active: weight != 1) weights the rows near contact in the loss (``near_contact``); the
    demonstrations must have recorded their ``min_clearance``. ``barrier`` (active: weight > 0) adds the
    barrier-condition loss (``barrier_loss``); the demonstrations must have recorded their conditions.

    If the model's env is a ``VecNormalize``, its observation (and reward) statistics are
    first set from the demonstrations so that BC and RL see identically normalised inputs.
    Each group is split into training and validation episodes on its own; observations of
    smaller swarms are padded with absent slots to the widest group's (``pad_slots``), and
    each group's returns are discounted over its own episodes.
    """
    if value_epochs > 0 and hasattr(model.policy, "value_net") and not all(g.whole_episodes for g in groups):
        raise ValueError(
            f"value_epochs={value_epochs} is invalid with thinned demonstrations (max_rows): the critic's returns need "
            "whole episodes; use value_epochs=0"
        )
    weighted = near is not None and near.active
    if weighted:
        near.check()
        if any(g.demos.min_clearance is None for g in groups):
            raise ValueError(f"near={near!r} is invalid with demonstrations that recorded no min_clearance")
    if barrier is not None:
        barrier.check()
    hinge = barrier is not None and barrier.active
    if hinge:
        if any(g.demos.barrier_g is None for g in groups):
            raise ValueError(f"barrier={barrier!r} is invalid with demonstrations that recorded no barrier conditions")
    normalizer = model.get_vec_normalize_env()
    width = max(g.demos.obs.shape[-1] for g in groups)
    splits = [g.demos.split(val_fraction) for g in groups]
    train_obs = np.concatenate([pad_slots(t.obs, width) for t, _ in splits])
    val_obs = np.concatenate([pad_slots(v.obs, width) for _, v in splits])
    if normalizer is not None and normalizer.norm_obs:
        normalizer.obs_rms.update(train_obs.astype(np.float64))

    def norm(obs):
        return (normalizer.normalize_obs(obs) if normalizer is not None else obs).astype(np.float32)

    report = behaviour_clone(
        model.policy,
        norm(train_obs),
        np.concatenate([t.actions for t, _ in splits]),
        norm(val_obs),
        np.concatenate([v.actions for _, v in splits]),
        epochs=epochs,
        batch_size=batch_size,
        learning_rate=learning_rate,
        seed=seed,
        train_weights=np.concatenate([near.row_weights(t.min_clearance) for t, _ in splits]) if weighted else None,
        barrier=barrier if hinge else None,
        train_barrier=stacked_conditions([t for t, _ in splits]) if hinge else None,
        val_barrier=stacked_conditions([v for _, v in splits]) if hinge else None,
    )
    if value_epochs > 0 and hasattr(model.policy, "value_net"):
        scale_rewards = normalizer is not None and normalizer.norm_reward
        if scale_rewards:
            for g in groups:
                normalizer.ret_rms.update(running_returns(g.demos.rewards, g.n_agents, g.max_cycles, model.gamma))
        returns = np.concatenate([
            discounted_returns(
                normalizer.normalize_reward(g.demos.rewards) if scale_rewards else g.demos.rewards,
                g.n_agents,
                g.max_cycles,
                model.gamma,
            )
            for g in groups
        ])  # fmt: skip
        obs = np.concatenate([pad_slots(g.demos.obs, width) for g in groups])
        model.policy.set_training_mode(True)
        report.value_loss_before, report.value_loss_after = pretrain_value(
            model.policy, norm(obs), returns, value_epochs, batch_size, learning_rate
        )
        model.policy.set_training_mode(False)
    return report
