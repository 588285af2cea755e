"""A permutation-invariant features extractor for SB3: one encoder per neighbour slot, pooled over present slots.

``SetFeaturesExtractor`` reads an observation through its named blocks
(``barswarm_env.observations``): the own block is passed through unchanged; every
neighbour slot (its fields except ``present``) goes through one shared small MLP
``phi``; the slot embeddings are pooled over the slots whose ``present`` flag is set by
each of ``pooling`` (``POOLINGS``: a mean and a max by default, or a sum; every pool is
zero when no slot is present); the features are ``[own, pool_1, pool_2, ...]``. With
``pair_features`` (``training.sb3.pair_features``: the slot's clearance and its inverse) the
encoder reads those too, computed from the slot's ``distance`` and the recorded
``contact_radius``. A scenario's blocks after the slots (``scenario_blocks``, the orchard's
trunks, goal and rows' direction) are read by ``training.sb3.trunk_block.ScenarioBlocks``: the
trunk slots through a second shared encoder pooled the same way, the rest passed through; the
features are then ``[own, pools of the neighbours, flat blocks, pools of the trunks]``. With
``near_slots`` K (``training.train --set-near-slots K``) the encoder (and the gate of ``training.sb3.gate``)
reads only the first K slots, the nearest, and the slots beyond them enter as one ``far_pool``
(``FAR_POOL_FIELDS``: the sums over the present ones of their relative position and orientation sine, and
their count, each divided by K), after the neighbours' pools: the cue that lets the expert on its nearest
49 slots aggregate as the whole law does (docs/results/2026-12-22-far-slots-cue.md). SB3's
actor and critic heads (``net_arch``) sit on top. A sum grows with the number of
neighbours, as the expert's velocity (a sum of pair terms) does; a mean and a max do not.

The output does not depend on the order of the present slots, nor on how many
absent (all-zero, ``present = 0``) slots pad the block, nor on the number of slots
at all: the slot count is read from the width of each batch, so weights trained with
K slots act on observations with any K. SB3's ``predict`` checks the width against
the training space; ``predict_any_slots`` calls the policy without that check.

Use it with ``policy_kwargs=set_policy_kwargs(own_size)`` (``training.train --policy set``).
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from barswarm_env.observations import NEIGHBOR

from ..core.layout import SLOT_FIELDS
from .pair_features import check_contact_radius, check_pair_features, pair_feature_values
from .trunk_block import ScenarioBlocks, check_blocks

#: Hidden sizes of the per-slot encoder ``phi`` (its last entry is the embedding width).
DEFAULT_EMBED = (64, 64)
#: The pools a set policy may concatenate (each over the present slots), and the default choice.
POOLINGS = ("mean", "max", "sum")
DEFAULT_POOLING = ("mean", "max")
#: What ``near_slots``' far pool holds (each a sum over the present slots beyond the nearest K, divided by K).
FAR_POOL_FIELDS = ("rel_x", "rel_y", "rel_sin", "count")
#: The slot fields the encoder reads: every field of the layout check's record except the presence flag.
ENCODED_FIELDS = tuple(name for name in SLOT_FIELDS if name != "present")


def _field_columns(names) -> list[int]:
    return [c for name in names for c in range(getattr(NEIGHBOR, name).start, getattr(NEIGHBOR, name).stop)]


def check_pooling(pooling) -> tuple[str, ...]:
    """``pooling`` as a tuple of distinct names from ``POOLINGS``; ``ValueError`` naming the value otherwise."""
    if isinstance(pooling, str) or not all(isinstance(p, str) for p in pooling):
        raise ValueError(f"pooling={pooling!r} is invalid: a list of names from {', '.join(POOLINGS)}")
    names = tuple(pooling)
    if not names or len(set(names)) != len(names) or not set(names) <= set(POOLINGS):
        raise ValueError(f"pooling={list(names)!r} is invalid: one or more distinct names from {', '.join(POOLINGS)}")
    return names


def check_near_slots(near_slots) -> int | None:
    """``near_slots`` as None (every slot through the encoder) or an int >= 1; ``ValueError`` naming it otherwise."""
    if near_slots is None:
        return None
    if isinstance(near_slots, bool) or not isinstance(near_slots, int) or near_slots < 1:
        raise ValueError(f"near_slots={near_slots!r} is invalid: must be None (every slot) or an int >= 1")
    return near_slots


class SetFeaturesExtractor(BaseFeaturesExtractor):
    """``[own block, pool(phi(slot)) for each pool in pooling]`` over the present slots, for any number of slots."""

    def __init__(
        self,
        observation_space: spaces.Box,
        own_size: int,
        embed=DEFAULT_EMBED,
        pooling=DEFAULT_POOLING,
        pair_features=(),
        contact_radius: float | None = None,
        scenario_blocks=(),
        near_slots: int | None = None,
    ):
        embed = [int(u) for u in embed]
        near_slots = check_near_slots(near_slots)
        scenario_blocks = check_blocks(scenario_blocks)
        pooling = check_pooling(pooling)
        pair_features = check_pair_features(pair_features)
        contact_radius = check_contact_radius(contact_radius, pair_features)
        if isinstance(own_size, bool) or not isinstance(own_size, int) or own_size < 0:
            raise ValueError(f"own_size={own_size!r} is invalid: must be an int >= 0")
        if not embed or any(u < 1 for u in embed):
            raise ValueError(f"embed={embed!r} is invalid: need at least one layer, every layer >= 1 unit")
        tail = ScenarioBlocks(scenario_blocks, embed, pooling, pair_features, contact_radius)
        width = int(observation_space.shape[0])
        if width < own_size + tail.width or (width - own_size - tail.width) % NEIGHBOR.size:
            raise ValueError(
                f"observation size {width} does not fit own_size={own_size} plus whole slots of {NEIGHBOR.size} "
                f"plus the scenario blocks {scenario_blocks} ({tail.width})"
            )
        far = 0 if near_slots is None else len(FAR_POOL_FIELDS)
        super().__init__(observation_space, features_dim=own_size + len(pooling) * embed[-1] + far + tail.features_dim)
        self.own_size, self.near_slots = own_size, near_slots
        self.pooling = pooling
        self.pair_features, self.contact_radius = pair_features, contact_radius
        self.register_buffer("encoded", torch.tensor(_field_columns(ENCODED_FIELDS)), persistent=False)
        self.present_column = NEIGHBOR.present.start
        self.distance_columns = slice(NEIGHBOR.distance.start, NEIGHBOR.distance.stop)
        layers, n_in = [], len(self.encoded) + len(pair_features)
        for units in embed:
            layers += [nn.Linear(n_in, units), nn.ReLU()]
            n_in = units
        self.phi = nn.Sequential(*layers)
        self.tail = tail if tail.width else None  # no module (and no state-dict entry) without scenario blocks

    def pools(self, h: torch.Tensor, present: torch.Tensor) -> list[torch.Tensor]:
        """Each of ``pooling`` of the embeddings ``h`` (B, K, E) over the slots where ``present`` (B, K, 1)."""
        count = present.sum(dim=1)  # (B, 1)
        total = (h * present).sum(dim=1)
        pools = {"sum": total, "mean": total / count.clamp(min=1)}
        if "max" in self.pooling:
            top = h.masked_fill(~present, float("-inf")).amax(dim=1) if h.shape[1] else total
            pools["max"] = torch.where(count > 0, top, torch.zeros_like(top))
        return [pools[name] for name in self.pooling]

    def slots(self, observations: torch.Tensor) -> torch.Tensor:
        """The slots the encoder reads (B, K, slot size): every slot, or with ``near_slots`` the first of them."""
        slots = self.all_slots(observations)
        return slots if self.near_slots is None else slots[:, : self.near_slots]

    def far_pool(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, len(FAR_POOL_FIELDS)) the sums over the present slots beyond ``near_slots``, divided by it."""
        far = self.all_slots(observations)[:, self.near_slots :]
        present = (far[..., self.present_column] > 0.5).unsqueeze(-1).to(far.dtype)  # (B, F, 1)
        rel = far[..., NEIGHBOR.rel_position.start : NEIGHBOR.rel_position.stop]
        sin = far[..., NEIGHBOR.rel_orientation.start : NEIGHBOR.rel_orientation.start + 1]
        return (torch.cat((rel, sin, torch.ones_like(sin)), -1) * present).sum(dim=1) / self.near_slots

    def all_slots(self, observations: torch.Tensor) -> torch.Tensor:
        """The neighbour slots (B, K, slot size) of observations (B, width), K read from the width."""
        batch, width = observations.shape
        tail = self.tail.width if self.tail is not None else 0
        n_slots, rest = divmod(width - self.own_size - tail, NEIGHBOR.size)
        if rest or n_slots < 0:
            raise ValueError(
                f"observation width {width} is not own_size={self.own_size} plus whole slots of {NEIGHBOR.size}"
                f" plus {tail} of scenario blocks"
            )
        return observations[:, self.own_size : width - tail].reshape(batch, n_slots, NEIGHBOR.size)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        width = observations.shape[1]
        tail = self.tail.width if self.tail is not None else 0
        own = observations[:, : self.own_size]
        slots = self.slots(observations)
        present = (slots[..., self.present_column] > 0.5).unsqueeze(-1)  # (B, K, 1)
        inputs = slots.index_select(-1, self.encoded)
        if self.pair_features:
            distance = slots[..., self.distance_columns]
            inputs = torch.cat((inputs, pair_feature_values(distance, self.pair_features, self.contact_radius)), -1)
        features = [own, *self.pools(self.phi(inputs), present)]  # phi(inputs): (B, K, E)
        if self.near_slots is not None:
            features.append(self.far_pool(observations))
        if self.tail is not None:
            features.append(self.tail(observations[:, width - tail :], self.pools))
        return torch.cat(features, dim=1)


def set_policy_kwargs(
    own_size: int,
    embed=DEFAULT_EMBED,
    pooling=DEFAULT_POOLING,
    pair_features=(),
    contact_radius=None,
    scenario_blocks=(),
    near_slots: int | None = None,
) -> dict:
    """The ``policy_kwargs`` entries that make an SB3 policy use ``SetFeaturesExtractor``.

    ``pair_features`` and ``contact_radius`` appear only when pair features are used,
    ``scenario_blocks`` only when the env has some (the orchard) and ``near_slots`` only when set, so a run
    without them records (and is rebuilt with) the same keywords as before they existed.
    """
    pair_features = check_pair_features(pair_features)
    kwargs = {"own_size": int(own_size), "embed": [int(u) for u in embed], "pooling": list(check_pooling(pooling))}
    if pair_features:
        radius = check_contact_radius(contact_radius, pair_features)
        kwargs.update(pair_features=list(pair_features), contact_radius=radius)
    scenario_blocks = check_blocks(scenario_blocks)
    if scenario_blocks:
        kwargs["scenario_blocks"] = scenario_blocks
    near_slots = check_near_slots(near_slots)
    if near_slots is not None:
        kwargs["near_slots"] = near_slots
    return {"features_extractor_class": SetFeaturesExtractor, "features_extractor_kwargs": kwargs}


def uses_set_extractor(model) -> bool:
    """Whether an SB3 model's policy reads its observations through ``SetFeaturesExtractor``."""
    return isinstance(getattr(model.policy, "features_extractor", None), SetFeaturesExtractor)


def predict_any_slots(model, obs: np.ndarray) -> np.ndarray:
    """Deterministic actions ``(n, action size)`` of a set-policy model for observations with any slot count.

    Does what SB3's ``policy.predict(obs, deterministic=True)`` does (squashed actions
    unscaled, Gaussian means clipped to the action box) without its check of the
    observation width against the training space.
    """
    policy = model.policy
    policy.set_training_mode(False)
    with torch.no_grad():
        tensor = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=policy.device)
        actions = policy._predict(tensor, deterministic=True).cpu().numpy()
    box = policy.action_space
    if policy.squash_output:
        actions = policy.unscale_action(actions)
    else:
        actions = np.clip(actions, box.low, box.high)
    return actions.astype(np.float32)
