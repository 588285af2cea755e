"""What every trainer's loaded policy shares: the check that an env's observations fit the trained layout.

``LayoutChecked`` is the base of the SB3, RLlib and BenchMARL policies (``training.sb3.policy``,
``training.rllib.policy``, ``training.benchmarl.policy``): it compares an env's observation
layout (``env.unwrapped.obs_layout``, the scenario's blocks after the neighbour slots) with the
run's ``config.json`` and raises ``LayoutMismatchError`` (a ``ValueError``, one line) when they
differ. ``scenario_blocks`` and ``slot_record`` are what a run records of that layout.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.observations import NEIGHBOR

#: The neighbour-slot fields a set policy depends on (``slot_record``): their layout must match, not the slot count.
SLOT_FIELDS = ("rel_position", "rel_orientation", "distance", "half_length", "present")


class LayoutMismatchError(ValueError):
    """The env's observation layout does not fit the one the model was trained on."""


def scenario_blocks(env) -> dict[str, int]:
    """{name: width} of the scenario's observation blocks after the neighbour slots (none for the plain scenarios)."""
    base = getattr(env, "unwrapped", env)
    return {name: int(sl.stop - sl.start) for name, sl in base.scenario_slices.items()}


def slot_record() -> dict:
    """The per-slot layout a set policy depends on: slot size and each field's ``[start, stop)``."""
    fields = {name: [getattr(NEIGHBOR, name).start, getattr(NEIGHBOR, name).stop] for name in SLOT_FIELDS}
    return {"slot_size": int(NEIGHBOR.size), "slot_fields": fields}


class LayoutChecked:
    """Shared by learned policies: refuse an env whose observations do not fit.

    Subclasses set ``KIND`` (how the message names them), ``name``, ``obs_size``,
    ``n_slots``, ``own_size`` and ``run_config`` (the training run's config.json), and
    define ``act(obs (N, size)) -> actions (N, action size)``; calling the policy on an
    observation dict acts for every agent in it. A policy with ``any_slots`` (the set
    policy, ``training.sb3.set_policy``) fits every env with the same block layout (own
    block size, slot size and slot fields, ``slot_record``), whatever its number of slots;
    any other fits only the exact observation size and slot count it was trained on.
    """

    KIND = "model"
    any_slots = False

    @property
    def trained_shield(self):
        """The ``training.core.shield.ShieldTraining`` the policy was trained with (None: without the filter).

        Evaluating it does not put the filter on: wear it with ``baselines.safety.shielded(policy, env)``.
        """
        from .shield import from_record

        return from_record(self.run_config)

    def _set_layout(self, run_config: dict, obs_size: int, name: str) -> None:
        """Record what ``check_env`` compares against: the run's config and its observation layout."""
        self.run_config = run_config
        self.name = name
        self.obs_size = int(obs_size)
        self.n_slots = int(run_config["observation"]["n_slots"])
        self.own_size = run_config["observation"].get("own_size")

    def check_env(self, env) -> None:
        """Raise ``LayoutMismatchError`` (a ``ValueError``, one line) unless ``env``'s observations fit."""
        base = getattr(env, "unwrapped", env)
        layout = base.obs_layout
        self._check_scenario_blocks(base)
        if self.any_slots:
            self._check_blocks(layout)
            return
        own_fits = self.own_size is None or layout.own_size == self.own_size
        size = base.observation_space(base.possible_agents[0]).shape[0]  # with a scenario's block (the orchard's)
        if size != self.obs_size or layout.n_slots != self.n_slots or not own_fits:
            trained = self.run_config.get("env", {})
            cfg = base.config
            raise LayoutMismatchError(
                f"{self.KIND} {self.name!r} expects observations of size {self.obs_size} ({self.n_slots} neighbour "
                f"slots; trained with n_bars={trained.get('n_bars')}, observed_neighbors="
                f"{trained.get('observed_neighbors')}, embodiment={trained.get('embodiment')}) but the env gives "
                f"size {size} ({layout.n_slots} slots; n_bars={cfg.n_bars}, observed_neighbors="
                f"{cfg.observed_neighbors}, embodiment={cfg.embodiment}): evaluate it on the env of its config.json"
            )

    def _check_scenario_blocks(self, base) -> None:
        """The scenario's blocks after the neighbour slots (the orchard's trunks, goal, ...) must be the trained ones.

        A record without ``scenario_blocks`` (a run from before it was written) is taken at its
        word only for an MLP, whose total size check covers them; a set policy reads everything
        after its own block as neighbour slots, so it was trained with none.
        """
        record = self.run_config["observation"]
        trained = record.get("scenario_blocks", None if not self.any_slots else {})
        now = scenario_blocks(base)
        if trained is not None and dict(trained) != now:
            raise LayoutMismatchError(
                f"{self.KIND} {self.name!r} was trained with the scenario observation blocks {dict(trained) or 'none'} "
                f"but the env (scenario={base.config.scenario!r}) gives {now or 'none'}: evaluate it on the env of "
                "its config.json"
            )

    def _check_blocks(self, layout) -> None:
        """Same own block size, slot size and slot fields (any slot count), else ``LayoutMismatchError``."""
        record = self.run_config["observation"]
        trained = {"own_size": self.own_size, **{k: record.get(k) for k in ("slot_size", "slot_fields")}}
        now = {"own_size": layout.own_size, **slot_record()}
        differ = [k for k in trained if trained[k] != now[k]]
        if differ:
            raise LayoutMismatchError(
                f"{self.KIND} {self.name!r} reads neighbour blocks of another layout: "
                + "; ".join(f"{k} trained {trained[k]}, env {now[k]}" for k in differ)
                + " (a set policy needs the same own block, slot size and slot fields; the slot count may differ)"
            )

    def __call__(self, observations: dict) -> dict:
        agents = list(observations)
        if not agents:
            return {}
        act = self.act(np.stack([observations[a] for a in agents]))
        return {a: act[k] for k, a in enumerate(agents)}
