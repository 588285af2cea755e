"""Barrier-condition loss of behaviour cloning: the safety filter's own discrete-time conditions as a hinge.

The safety filter (``baselines.safety.filter.SafetyFilter``) turns each bar's observation into linear
conditions G x >= b on its normalised twist x (``baselines.safety.barrier.linear_constraints``: one per
endpoint candidate of every observed neighbour); the actuator's lag in them is evaluated at a proposal,
here the expert's label, so that they are linear in x. At data collection (expert demonstrations and
DAgger visits) ``barrier_rows`` stores, per (step, bar) row, the ``constraints`` conditions nearest to
binding at the label (signed distance (g . x - b) / |g| smallest first, the filter's own QP choice);
rows with fewer conditions are padded with g = 0, b = 0, which the loss ignores (|g| = 0: nothing to
keep). ``behaviour_clone`` then adds

    weight * mean over rows of sum_c relu(b_c + margin - g_c . a)^2 / |g_c|^2

to its MSE, a the policy's deterministic action clipped to the action box (what the env executes):
each condition's violation in action units, squared, with an optional extra ``margin`` (m) on b.
With ``relative`` each stored b is first lowered to g . label where the label itself breaks the condition
(the expert's own action sits inside the filter's margin in about a fifth of the crowded rows): the policy
is then asked to be no less safe than the expert per condition, not to be safer than it.

Rigid bars only: the unicycles' action is not the twist (``bodies.UnicycleBody``'s map is not
linear), so the option is refused for them. ``training.train --bc-barrier-weight W
--bc-barrier-margin DELTA``; the default weight 0 is off.

``sizes`` (``--bc-barrier-sizes N ...``) puts the term on the rows of those swarm sizes only (and of their
crowded DAgger copies, which have as many bars): the rows of every other size store no condition (all
padding, g = 0, b = 0), so the loss leaves them to the MSE, and their conditions are not computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.safety.barrier import linear_constraints
from baselines.safety.bodies import action_is_twist
from baselines.safety.settings import ShieldSettings

#: |g|^2 at or below this marks a padded (or empty) condition, left out of the loss.
INACTIVE_NORM2 = 1e-12


@dataclass(frozen=True)
class BarrierLoss:
    """The barrier-condition term of the BC loss (``training.train``'s ``--bc-barrier-*`` take their defaults here)."""

    #: Weight of the term in the BC loss (0: off).
    weight: float = 0.0
    #: Extra margin (m) added to every condition's b: the policy is asked for that much more than the filter.
    margin: float = 0.0
    #: Conditions stored per row, nearest to binding at the label first (the filter's QP size).
    constraints: int = ShieldSettings.qp_constraints
    #: Lower each condition's b to g . label where the label breaks it (no less safe than the expert).
    relative: bool = False
    #: Swarm sizes (bar counts) whose rows carry the conditions; empty: every size.
    sizes: tuple[int, ...] = ()

    @property
    def active(self) -> bool:
        return self.weight > 0

    def applies_to(self, n_bars: int) -> bool:
        """Do the rows of an ``n_bars``-bar swarm carry the conditions (``sizes`` empty or naming it)?"""
        return not self.sizes or n_bars in self.sizes

    def check(self) -> None:
        """Raise ``TypeError`` (wrong type) or ``ValueError`` naming the field, the value and what is allowed."""
        for name, ok, allowed in (
            ("weight", lambda v: v >= 0, ">= 0 (0: off)"),
            ("margin", lambda v: v >= 0, ">= 0 (metres)"),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{name}={value!r} is invalid: must be a number {allowed}")
            if not (math.isfinite(value) and ok(value)):
                raise ValueError(f"{name}={value!r} is invalid: must be {allowed}")
        if not isinstance(self.relative, bool):
            raise TypeError(f"relative={self.relative!r} is invalid: must be a bool")
        value = self.constraints
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"constraints={value!r} is invalid: must be an int >= 1")
        sizes = self.sizes
        if not isinstance(sizes, tuple):
            raise TypeError(f"sizes={sizes!r} is invalid: must be a tuple of swarm sizes (ints >= 2, empty: all)")
        for n in sizes:
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
                raise ValueError(f"sizes={sizes!r} is invalid: every size must be an int >= 2, got {n!r}")
        if len(set(sizes)) != len(sizes):
            raise ValueError(f"sizes={sizes!r} is invalid: every size at most once")


def check_embodiment(config) -> None:
    """ValueError unless ``config`` is the rigid-bar embodiment (the only one whose action is the filter's twist)."""
    if not action_is_twist(config.embodiment):
        raise ValueError(
            f"embodiment={config.embodiment!r} is invalid with the barrier loss: it needs embodiment='bar' "
            "(the unicycles' robot commands map to the bar's twist non-linearly)"
        )


def barrier_rows(safety_filter, obs: np.ndarray, labels: np.ndarray, constraints: int, relative: bool = False):
    """``(g [N, M, 3], b [N, M])`` float32: per bar, the M = ``constraints`` conditions g . x >= b of
    ``safety_filter`` (its env's ``SafetyFilter``) nearest to binding at ``labels`` (the lag evaluated there),
    padded with g = 0, b = 0. ``obs`` [N, obs size] and ``labels`` [N, 3] are every bar of one step, in order.
    ``relative``: each b lowered to g . label where the label breaks the condition (``BarrierLoss.relative``)."""
    f = safety_filter
    check_embodiment(f.config)
    obs = np.asarray(obs, dtype=float)
    x = np.minimum(np.maximum(np.asarray(labels, dtype=float), -1.0), 1.0)  # what the filter proposes
    f._check_shapes(obs, x, 3)
    v_prev = obs[:, f.layout.own_velocity]
    lag = f.actuator.lag(v_prev, x * f.scale)
    g, b = linear_constraints(f.barriers(obs), f.scale, v_prev, lag, f.config.dt, f.curvature)
    norm = np.linalg.norm(g, axis=-1)
    slack = np.einsum("nkc,nc->nk", g, x) - b
    distance = np.where(norm > 0, slack / np.where(norm > 0, norm, 1.0), np.inf)  # empty slots: never binding
    order = np.argsort(distance, axis=1, kind="stable")[:, :constraints]
    g_m = np.take_along_axis(g, order[..., None], 1)
    b_m = np.take_along_axis(b, order, 1)
    if relative:
        b_m = np.minimum(b_m, np.einsum("nmc,nc->nm", g_m, x))  # never above what the label itself gives
    keep = np.take_along_axis(norm, order, 1) > 0
    out_g = np.zeros((len(obs), constraints, 3), dtype=np.float32)
    out_b = np.zeros((len(obs), constraints), dtype=np.float32)
    m = order.shape[1]
    out_g[:, :m] = np.where(keep[..., None], g_m, 0.0)
    out_b[:, :m] = np.where(keep, b_m, 0.0)
    return out_g, out_b


def no_conditions(n_rows: int, constraints: int):
    """``(g, b)`` of ``n_rows`` rows without any condition (all padding: the loss ignores them), as ``barrier_rows``."""
    return np.zeros((n_rows, constraints, 3), dtype=np.float32), np.zeros((n_rows, constraints), dtype=np.float32)


def barrier_penalty(actions, g, b, margin: float):
    """(rows,) torch: sum_c relu(b_c + margin - g_c . a)^2 / |g_c|^2 over each row's active conditions, a clipped
    to [-1, 1]; ``actions`` [R, 3], ``g`` [R, M, 3], ``b`` [R, M] torch tensors."""
    import torch

    a = torch.clamp(actions, -1.0, 1.0)
    norm2 = (g * g).sum(dim=-1)
    active = norm2 > INACTIVE_NORM2
    violation = torch.relu(b + margin - torch.einsum("rmc,rc->rm", g, a))
    per = torch.where(active, violation**2 / torch.where(active, norm2, torch.ones_like(norm2)), 0.0)
    return per.sum(dim=-1)
