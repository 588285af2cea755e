"""A learned, min-pooled per-neighbour gate on the set policy's action (``training.train --set-gate``).

``GatedSetPolicy`` is SB3's ``ActorCriticPolicy`` with the set extractor
(``training.sb3.set_policy``) whose Gaussian mean is gated: the head proposes a mean a (as the
ungated policy does) and the policy's mean is ``a * g``, with

    g = min over present slots k of sigmoid(psi(x_k))      (1 when no slot is present),

``psi`` a small shared MLP (``GateNet``; its output bias starts at ``INIT_BIAS``, its last weights
at 0, so that g starts near 1) and ``x_k`` four features of slot k and of the proposal
(``GATE_FEATURES``): the clearance c_k = d_k - 2 r (the slot's ``distance`` less the env's
``contact_radius`` twice), its bounded inverse (``training.sb3.pair_features``), the closing speed
closing_k = -rate_k . v(a) and closing_k / max(c_k, ``INVERSE_CLEARANCE_FLOOR``) (an inverse time to
contact). ``rate_k`` is the gradient of the segment distance with respect to the own pose, computed
from the slot's fields by ``training.sb3.segment_rate``; v(a) is the body velocity the action
(clipped to the action box, as the env executes it) commands, ``a * velocity_scale``, the scale the
env's own conversion gives (``barswarm_env.actions.body_to_world`` at heading 0). Everything of psi
is learned: the imitation losses (BC, DAgger: the MSE on the mean) and PPO's log-probabilities all
see the gated mean, because ``forward``, ``evaluate_actions`` and ``get_distribution`` (hence
``predict``, ``_predict`` and ``predict_any_slots``) build the distribution from it; gradients flow
through a and through the gate.

Bars only (``check_gate_embodiment``): a unicycle's action is not a body velocity. The
``policy_kwargs`` entry ``gate`` (``gate_settings``) is recorded in ``config.json``'s ``policy`` and
in ``model.zip``; ``load_policy`` rebuilds the policy from it.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from barswarm_env.observations import NEIGHBOR, ObservationLayout

from .pair_features import INVERSE_CLEARANCE_FLOOR, pair_feature_values
from .segment_rate import segment_distance_and_rate
from .set_policy import SetFeaturesExtractor

#: Hidden sizes of the gate's MLP psi (ReLU), and the starting bias of its output: sigmoid(4) = 0.982.
DEFAULT_HIDDEN = (16,)
INIT_BIAS = 4.0
#: What psi reads per slot, in this order.
GATE_FEATURES = ("clearance", "bounded_inverse_clearance", "closing_speed", "closing_over_clearance")
#: The keys of the ``gate`` record.
GATE_KEYS = ("velocity_scale", "contact_radius", "hidden")


def check_gate_embodiment(config) -> None:
    """``ValueError`` unless the env's action is the bar's normalised body velocity (the safety filter's twist)."""
    from baselines.safety.bodies import action_is_twist

    if not action_is_twist(config.embodiment):
        raise ValueError(
            f"embodiment={config.embodiment!r} is invalid with the set gate: it needs the rigid bars "
            "(embodiment=bar), whose action is a body velocity"
        )


def gate_settings(config, hidden=DEFAULT_HIDDEN) -> dict:
    """The ``gate`` record for an env config: the action's velocity scale, the contact radius, psi's layers."""
    check_gate_embodiment(config)
    from barswarm_env.actions import body_to_world

    scale = body_to_world(np.eye(3), np.zeros(3), config).diagonal()
    return check_gate_record(
        {
            "velocity_scale": [float(x) for x in scale],
            "contact_radius": float(config.contact_radius),
            "hidden": [int(u) for u in hidden],
        }
    )


def check_gate_record(record) -> dict:
    """A ``gate`` record with its three keys and sane values; ``ValueError`` naming what is wrong otherwise."""
    if not isinstance(record, dict) or set(record) != set(GATE_KEYS):
        raise ValueError(f"gate={record!r} is invalid: a mapping with exactly the keys {', '.join(GATE_KEYS)}")
    scale, radius, hidden = (record[k] for k in GATE_KEYS)
    if not isinstance(scale, list) or len(scale) != 3 or not all(_positive(x) for x in scale):
        raise ValueError(f"gate velocity_scale={scale!r} is invalid: three finite numbers > 0")
    if not (_positive(radius) or radius == 0):
        raise ValueError(f"gate contact_radius={radius!r} is invalid: a finite number >= 0")
    if not isinstance(hidden, list) or not all(type(u) is int and u >= 1 for u in hidden):
        raise ValueError(f"gate hidden={hidden!r} is invalid: a list of layer widths >= 1")
    return record


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


class GateNet(nn.Module):
    """psi: ``len(GATE_FEATURES)`` inputs -> hidden ReLU layers -> 1, its output layer starting at 0 weights."""

    def __init__(self, hidden=DEFAULT_HIDDEN):
        super().__init__()
        layers, n_in = [], len(GATE_FEATURES)
        for units in hidden:
            layers += [nn.Linear(n_in, int(units)), nn.ReLU()]
            n_in = int(units)
        out = nn.Linear(n_in, 1)
        nn.init.zeros_(out.weight)
        nn.init.constant_(out.bias, INIT_BIAS)
        self.net = nn.Sequential(*layers, out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def gate_inputs(slots, present, own_half_length, action, velocity_scale, contact_radius):
    """(B, K, 4) features ``GATE_FEATURES`` of slots (B, K, slot size) for proposed actions (B, 3).

    An absent slot (``present`` False, (B, K, 1)) gets rate 0, so that its (unused) features stay finite.
    """
    _, rate = segment_distance_and_rate(
        slots[..., NEIGHBOR.rel_position],
        slots[..., NEIGHBOR.rel_orientation],
        slots[..., NEIGHBOR.half_length],
        own_half_length.unsqueeze(1),
    )
    rate = torch.where(present, rate, torch.zeros_like(rate))
    velocity = action * velocity_scale  # (B, 3)
    closing = -(rate * velocity.unsqueeze(1)).sum(-1, keepdim=True)  # (B, K, 1)
    distance = slots[..., NEIGHBOR.distance]
    clear = pair_feature_values(distance, ("clearance", "bounded_inverse_clearance"), contact_radius)
    inverse_time = closing / clear[..., :1].clamp(min=INVERSE_CLEARANCE_FLOOR)
    return torch.cat((clear, closing, inverse_time), -1)


class GatedSetPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` with the set extractor whose Gaussian mean is ``a * g`` (see the module)."""

    def __init__(self, *args, gate: dict, **kwargs):
        self.gate_record = check_gate_record(gate)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError(f"the set gate needs a Gaussian action (PPO without gSDE), not {self.action_dist!r}")
        if not isinstance(self.features_extractor, SetFeaturesExtractor) or not self.share_features_extractor:
            raise ValueError("the set gate needs the shared set extractor (training.sb3.set_policy)")
        self.gate_net = GateNet(self.gate_record["hidden"])  # before the optimizer, which _build makes last
        scale = torch.tensor(self.gate_record["velocity_scale"], dtype=torch.float32)
        self.register_buffer("velocity_scale", scale, persistent=False)
        self.register_buffer("action_low", torch.as_tensor(self.action_space.low), persistent=False)
        self.register_buffer("action_high", torch.as_tensor(self.action_space.high), persistent=False)
        super()._build(lr_schedule)

    def slot_gates(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-slot gate values (B, K, 1; 1 for an absent slot) and psi's inputs (B, K, 4) for (B, width), (B, 3)."""
        obs = obs.float()
        slots = self.features_extractor.slots(obs)  # (B, K, slot size)
        present = slots[..., NEIGHBOR.present] > 0.5  # (B, K, 1)
        proposal = torch.maximum(torch.minimum(action, self.action_high), self.action_low)
        own_half = obs[:, ObservationLayout.own_half_length]
        x = gate_inputs(slots, present, own_half, proposal, self.velocity_scale, self.gate_record["contact_radius"])
        per_slot = torch.sigmoid(self.gate_net(x))
        return torch.where(present, per_slot, torch.ones_like(per_slot)), x

    def gate(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """g (B, 1) for observations (B, width) and proposed means (B, 3): the least of ``slot_gates``."""
        per_slot, _ = self.slot_gates(obs, action)
        if per_slot.shape[1] == 0:
            return torch.ones_like(action[:, :1])
        return per_slot.amin(dim=1)

    def _gated_distribution(self, obs, latent_pi):
        mean = self.action_net(latent_pi)
        return self.action_dist.proba_distribution(mean * self.gate(obs, mean), self.log_std)

    def forward(self, obs, deterministic: bool = False):
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(obs))
        values = self.value_net(latent_vf)
        distribution = self._gated_distribution(obs, latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob

    def evaluate_actions(self, obs, actions):
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(obs))
        distribution = self._gated_distribution(obs, latent_pi)
        return self.value_net(latent_vf), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs):
        latent_pi = self.mlp_extractor.forward_actor(self.extract_features(obs))
        return self._gated_distribution(obs, latent_pi)
