"""The set policy's reading of a scenario's observation blocks after the neighbour slots (the orchard's).

A scenario may append blocks after the neighbour slots (``env.unwrapped.scenario_slices``;
the orchard's ``trunks``, and for transit ``goal`` and ``row_direction``). ``ScenarioBlocks``
is the part of ``training.sb3.set_policy.SetFeaturesExtractor`` that reads them:

* the ``trunks`` block (``TRUNK_BLOCK``) is a set of trunk slots (``TRUNK`` of
  ``barswarm_env.scenarios.orchard.scenario``: relative position, radius, exact distance,
  presence), read like the neighbour slots: one shared encoder ``phi`` over each slot's
  fields except ``present`` (with ``pair_features``: also the trunk clearance g = D - r and
  1 / max(g, ``INVERSE_CLEARANCE_FLOOR``), r the bar's ``contact_radius``, the quantities the
  orchard expert's trunk barrier is a function of), pooled over the present trunks by the
  extractor's pools (every pool 0 with none present);
* every other block (a goal offset, a direction) is passed through unchanged.

``blocks`` is the ordered list of ``[name, width]`` the run records
(``config.json["observation"]["scenario_blocks"]``, in the env's order); the blocks sit at the
end of the observation in that order, so the neighbour slot count stays what the width says.
"""

from __future__ import annotations

import torch
from torch import nn

from barswarm_env.scenarios.orchard.scenario import TRUNK

from .pair_features import INVERSE_CLEARANCE_FLOOR

#: The scenario block read as a set of trunk slots (the orchard's); any other block is passed through.
TRUNK_BLOCK = "trunks"
#: The trunk slot fields the encoder reads (every field but the presence flag).
TRUNK_ENCODED = ("rel_position", "radius", "distance")


def check_blocks(blocks) -> list[list]:
    """``blocks`` as a list of ``[name, width]`` (names distinct, widths >= 1, trunks whole slots); ``ValueError``."""
    if isinstance(blocks, dict):
        blocks = list(blocks.items())
    try:
        pairs = [[str(name), width] for name, width in blocks]
    except (TypeError, ValueError):
        raise ValueError(f"scenario_blocks={blocks!r} is invalid: a list of [name, width] pairs") from None
    names = [name for name, _ in pairs]
    bad = [
        (name, width)
        for name, width in pairs
        if isinstance(width, bool) or not isinstance(width, int) or width < 1
        or (name == TRUNK_BLOCK and width % TRUNK.size)
    ]  # fmt: skip
    if bad or len(set(names)) != len(names):
        raise ValueError(
            f"scenario_blocks={pairs!r} is invalid: distinct names, widths ints >= 1 ({TRUNK_BLOCK!r}: a multiple "
            f"of the trunk slot size {TRUNK.size})"
        )
    return pairs


def _columns(fields) -> list[int]:
    return [c for name in fields for c in range(getattr(TRUNK, name).start, getattr(TRUNK, name).stop)]


class ScenarioBlocks(nn.Module):
    """The features of the blocks after the slots: the flat blocks as they are, then each pool of the trunk set."""

    def __init__(self, blocks, embed, pooling, pair_features=(), contact_radius=None):
        super().__init__()
        self.blocks = check_blocks(blocks)
        self.width = sum(width for _, width in self.blocks)
        self.pooling, self.pair_features, self.contact_radius = tuple(pooling), tuple(pair_features), contact_radius
        self.flat_size = sum(width for name, width in self.blocks if name != TRUNK_BLOCK)
        self.has_trunks = any(name == TRUNK_BLOCK for name, _ in self.blocks)
        self.register_buffer("encoded", torch.tensor(_columns(TRUNK_ENCODED)), persistent=False)
        layers, n_in = [], len(self.encoded) + len(self.pair_features)
        for units in embed if self.has_trunks else ():
            layers += [nn.Linear(n_in, units), nn.ReLU()]
            n_in = units
        self.phi = nn.Sequential(*layers)
        self.features_dim = self.flat_size + (len(self.pooling) * int(embed[-1]) if self.has_trunks else 0)

    def trunk_inputs(self, slots: torch.Tensor) -> torch.Tensor:
        """(B, M, inputs): each trunk slot's encoded fields, then its clearance features (``pair_features``)."""
        inputs = slots.index_select(-1, self.encoded)
        if not self.pair_features:
            return inputs
        clearance = slots[..., TRUNK.distance] - self.contact_radius  # one body: the trunk's surface is in D
        values = {"clearance": clearance, "inverse_clearance": 1.0 / clearance.clamp(min=INVERSE_CLEARANCE_FLOOR)}
        return torch.cat((inputs, *(values[name] for name in self.pair_features)), -1)

    def forward(self, tail: torch.Tensor, pool) -> torch.Tensor:
        """``tail`` (B, width): the observation's last ``width`` columns; ``pool(h, present)``: the pools."""
        flat, trunk_pools, start = [], [], 0
        for name, width in self.blocks:
            block = tail[:, start : start + width]
            start += width
            if name != TRUNK_BLOCK:
                flat.append(block)
                continue
            slots = block.reshape(len(block), width // TRUNK.size, TRUNK.size)
            present = slots[..., TRUNK.present] > 0.5  # (B, M, 1)
            trunk_pools = pool(self.phi(self.trunk_inputs(slots)), present)
        return torch.cat((*flat, *trunk_pools), dim=1)
