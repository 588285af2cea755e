"""barswarm as a TorchRL env: ``make_torchrl_env(**env_kwargs)`` (needs the ``benchmarl`` extra, for torchrl).

``make_torchrl_env`` wraps ``barswarm_v0.parallel_env(**env_kwargs)`` in
``torchrl.envs.PettingZooWrapper`` with one agent group, ``"bar"`` (every
``bar_k``, stacked in agent order: ``("bar", "observation")`` is (N, obs size),
``("bar", "action")`` (N, action size), ``("bar", "reward")`` (N, 1)), the
global ``state()`` under ``"state"`` (8 floats per bar), and each agent's step
infos under ``("bar", "info")`` (``new_contacts``: contact events the bar took
part in this step). With ``aec=True`` it wraps the AEC form ``barswarm_v0.env``
instead, with ``use_mask=True``: one bar acts per TorchRL step and
``("bar", "mask")`` says which.

With ``shield=ShieldTraining(...)`` (``training.core.shield``; parallel form only) the parallel
env is wrapped in ``baselines.safety.ShieldedEnv`` first: the physics runs the filtered action
(TorchRL's ``("bar", "action")`` stays the policy's own), ``("bar", "reward")`` pays the
intervention penalty, and ``("bar", "info")`` gains ``shield_intervened``, ``shield_change`` and
``shield_fallback`` of the step.

Unless ``swarm_metrics=False``, the ``SwarmMetrics`` transform adds the
swarm's metrics after every reset and step, one float each, under
``("swarm", name)`` for ``name`` in ``SWARM_KEYS``: ``j_reduction``
(1 - J / J at the episode's reset, nan when J is 0 there, as ``training.compare`` reports it at the
end), ``lyapunov`` (J), ``diameter``, ``min_distance`` (m), ``collisions``
(contact events so far in the episode), ``steps_in_contact`` and
``polar_order``; they are the values of the env's ``swarm_metrics()``. Loggers
read them from the collected tensordicts (``training.benchmarl.task`` logs
them per evaluation next to the return).

With ``neighbor_sets=True`` the ``NeighborSets`` transform also splits each
observation by its named slices into ``("bar", "own")`` (N, own size) and
``("bar", "neighbors")`` (N, n_slots, 7), the set input of BenchMARL's DeepSets.

Seeding: ``seed`` is given to the wrapper, which resets the env with it once when
it is built (to read the specs); every TorchRL reset after that, the first one
included, continues that env's random stream. So the first episode starts as a
PettingZoo env's second reset after ``reset(seed=seed)`` does.

Failed bars (``failure_step``, ``failure_rate``; docs/imperfections.md): the wrapper is built
with ``use_mask=True`` and ``done_on_any=False``, so a bar that fails is done from its step on,
``("bar", "mask")`` is False for it, its later observations and rewards are zeros (TorchRL's
padding of a dead agent), and the episode goes on until every bar is done.
"""

from __future__ import annotations

import math
from functools import partial

import torch
from torchrl.data import Composite, Unbounded
from torchrl.envs import Compose, PettingZooWrapper, Transform, TransformedEnv

from barswarm_env import NEIGHBOR, barswarm_v0

GROUP = "bar"
METRICS_KEY = "swarm"
#: ``swarm_metrics()`` entries copied into the tensordict (``j_reduction`` is derived from ``lyapunov``).
SWARM_KEYS = ("j_reduction", "lyapunov", "diameter", "min_distance", "collisions", "steps_in_contact", "polar_order")
#: Keys of the split observation (``neighbor_sets=True``) in the group.
OWN_KEY, NEIGHBORS_KEY = "own", "neighbors"


def split_observation(obs, layout):
    """``(own (..., own size), neighbors (..., n_slots, 7))`` of observations ``(..., size)`` (torch or numpy)."""
    own = obs[..., slice(0, layout.own_size)]
    neighbors = obs[..., layout.neighbors].reshape(*obs.shape[:-1], layout.n_slots, NEIGHBOR.size)
    return own, neighbors


def _barswarm(pz_env):
    """The ``BarSwarmParallelEnv`` under a parallel or AEC PettingZoo env (or the wrappers around them)."""
    base = pz_env
    while not hasattr(base, "swarm_metrics"):
        inner = getattr(base, "env", None)
        if inner is None:
            raise TypeError(f"{type(pz_env).__name__} holds no barswarm env (nothing with swarm_metrics())")
        base = inner
    return base


class SwarmMetrics(Transform):
    """Writes the barswarm env's ``swarm_metrics()`` under ``("swarm", name)`` after every reset and step."""

    def __init__(self):
        super().__init__(in_keys=[], out_keys=[(METRICS_KEY, k) for k in SWARM_KEYS])
        self._j0 = None
        self._base = None

    def _write(self, td):
        metrics = self._base.swarm_metrics()
        values = {k: metrics[k] for k in SWARM_KEYS if k != "j_reduction"}
        # nan when J_0 = 0 (no edge at reset, e.g. a sparse proximity graph), as in the evaluation's summaries
        values["j_reduction"] = 1.0 - metrics["lyapunov"] / self._j0 if self._j0 > 0.0 else math.nan
        for k in SWARM_KEYS:
            td.set((METRICS_KEY, k), torch.tensor([float(values[k])], dtype=torch.float32, device=td.device))
        return td

    def _reset(self, tensordict, tensordict_reset):
        # looked up at every reset (a cloned transform gets its own parent), kept for the steps:
        # attribute look-ups through TorchRL's env chain cost more than the metrics
        self._base = _barswarm(self.parent.base_env._env)
        self._j0 = float(self._base.swarm_metrics()["lyapunov"])
        return self._write(tensordict_reset)

    def _step(self, tensordict, next_tensordict):
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec):
        shape, device = observation_spec.shape, observation_spec.device
        observation_spec[METRICS_KEY] = Composite(
            {k: Unbounded(shape=(*shape, 1), dtype=torch.float32, device=device) for k in SWARM_KEYS},
            shape=shape,
            device=device,
        )
        return observation_spec


class NeighborSets(Transform):
    """Adds ``("bar", "own")`` and ``("bar", "neighbors")``: each observation split into its own block and its slots.

    For set models: BenchMARL's DeepSets policy pools over the ``n_slots`` neighbour
    slots (each ``NEIGHBOR.size`` floats, empty slots are zeros with ``present`` 0).
    """

    def __init__(self, layout):
        super().__init__(in_keys=[(GROUP, "observation")], out_keys=[(GROUP, OWN_KEY), (GROUP, NEIGHBORS_KEY)])
        self.layout = layout

    def _call(self, td):
        own, neighbors = split_observation(td.get((GROUP, "observation")), self.layout)
        td.set((GROUP, OWN_KEY), own)
        td.set((GROUP, NEIGHBORS_KEY), neighbors)
        return td

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec):
        obs = observation_spec[GROUP, "observation"]
        agents, layout = obs.shape[:-1], self.layout
        make = partial(Unbounded, dtype=obs.dtype, device=obs.device)
        observation_spec[GROUP, OWN_KEY] = make(shape=(*agents, layout.own_size))
        observation_spec[GROUP, NEIGHBORS_KEY] = make(shape=(*agents, layout.n_slots, NEIGHBOR.size))
        return observation_spec


def make_torchrl_env(
    *,
    aec: bool = False,
    seed: int | None = None,
    device="cpu",
    swarm_metrics: bool = True,
    neighbor_sets: bool = False,
    render_mode: str | None = None,
    shield=None,
    **env_kwargs,
):
    """A TorchRL env of barswarm: ``PettingZooWrapper`` with group ``"bar"``, the state, and the swarm metrics.

    ``env_kwargs`` are ``barswarm_v0.parallel_env``'s (``config`` or any ``BarSwarmConfig``
    field, e.g. ``scenario``, ``embodiment``, ``topology``); ``aec=True`` wraps the AEC
    form with ``use_mask=True``; ``shield`` (a ``training.core.shield.ShieldTraining``) puts the
    safety filter and its penalty before the physics. Returns the wrapper, or a ``TransformedEnv`` around it
    with ``SwarmMetrics`` (the default) and, with ``neighbor_sets=True``, ``NeighborSets``.
    """
    for name, flag in (("aec", aec), ("swarm_metrics", swarm_metrics), ("neighbor_sets", neighbor_sets)):
        if not isinstance(flag, bool):
            raise TypeError(f"{name} must be True or False, got {flag!r}")
    maker = barswarm_v0.env if aec else barswarm_v0.parallel_env
    pz_env = maker(render_mode=render_mode, **env_kwargs)
    if shield is not None:
        if aec:
            raise ValueError("shield is invalid with aec=True: the safety filter acts on the whole swarm's step")
        from baselines.safety import ShieldedEnv

        pz_env = ShieldedEnv(pz_env, shield.settings, shield.penalty)
    agents = list(pz_env.possible_agents)
    failures = _barswarm(pz_env).failed_bars_possible
    env = PettingZooWrapper(
        env=pz_env,
        return_state=True,
        group_map={GROUP: agents},
        use_mask=aec or failures,
        done_on_any=False if failures else None,  # failed bars: the episode goes on until every bar is done
        categorical_actions=True,
        seed=seed,
        device=device,
    )
    transforms = [SwarmMetrics()] if swarm_metrics else []
    if neighbor_sets:
        transforms.append(NeighborSets(_barswarm(pz_env).obs_layout))
    return TransformedEnv(env, Compose(*transforms)) if transforms else env
