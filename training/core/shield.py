"""Training with the safety filter in the loop: ``ShieldTraining`` (the filter's settings and the penalty), once.

All three trainers take ``--shield`` (the physics runs the action of ``baselines.safety.SafetyFilter``
applied to the policy's own action, from the observation the env last returned; the learner keeps
its own sampled action), ``--shield-penalty W`` (a reward term ``-W * shield_change`` per
agent-step, ``shield_change`` = |filtered - proposed| in the filter's normalised twist units;
0: none; default ``ShieldTraining.penalty``) and ``--shield-setting KEY=VALUE`` (any
``ShieldSettings`` field). The SB3 trainer also takes ``--shield-penalty-kind`` (``PENALTY_KINDS``):
``size`` pays ``W * shield_change`` (the default), ``count`` pays ``W`` for every agent-step the filter
changed, however little (``shield_intervened``), so that a policy cannot lean on many small corrections.
``shield_training`` turns those options into a ``ShieldTraining`` (or None without ``--shield``),
``record`` is what a run's ``config.json["shield"]`` holds and ``from_record`` reads it back
(``trained_with_shield`` for loaders and ``training.compare``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field

from baselines.safety import ShieldSettings

#: ``config.json`` key of the shield record (absent or None: trained without the filter).
RECORD_KEY = "shield"
#: Per-rollout statistics the trainers log (TensorBoard ``shield/<name>``, RLlib ``env_runners/shield/<name>``,
#: BenchMARL ``collection/barswarm/shield_<name>``): agent-steps the filter changed / agent-steps, and the
#: mean |filtered - proposed| over all agent-steps.
STAT_NAMES = ("intervention_rate", "mean_change")
#: What the penalty pays per agent-step: ``size`` W * shield_change, ``count`` W * shield_intervened (0 or 1).
PENALTY_KINDS = ("size", "count")


@dataclass(frozen=True)
class ShieldTraining:
    """The filter in the training loop: its settings and the intervention penalty."""

    #: W of the reward term -W * shield_change per agent-step (0: the filter acts, nothing is paid for it).
    penalty: float = 1.0
    settings: ShieldSettings = field(default_factory=ShieldSettings)
    #: ``PENALTY_KINDS``: the penalty per agent-step is W * shield_change (size) or W * shield_intervened (count).
    penalty_kind: str = "size"

    def __post_init__(self):
        p = self.penalty
        if isinstance(p, bool) or not isinstance(p, numbers.Real) or not math.isfinite(p):
            raise ValueError(f"ShieldTraining.penalty={p!r} is invalid: must be a finite number >= 0")
        if p < 0:
            raise ValueError(f"ShieldTraining.penalty={p!r} is invalid: must be >= 0 (0: no penalty)")
        if not isinstance(self.settings, ShieldSettings):
            raise TypeError(f"ShieldTraining.settings={self.settings!r} is invalid: must be a ShieldSettings")
        if self.penalty_kind not in PENALTY_KINDS:
            raise ValueError(
                f"ShieldTraining.penalty_kind={self.penalty_kind!r} is invalid: choose from {', '.join(PENALTY_KINDS)}"
            )

    def paid(self, change, intervened):
        """Per agent-step penalty (before the weight W): ``change`` (size) or ``intervened`` as 0/1 (count)."""
        return change if self.penalty_kind == "size" else intervened.astype(float)

    def record(self) -> dict:
        """``config.json["shield"]`` of a run trained with the filter."""
        record = {"penalty": float(self.penalty), "settings": dataclasses.asdict(self.settings)}
        if self.penalty_kind != ShieldTraining.penalty_kind:  # records of size-penalty runs keep their one format
            record["penalty_kind"] = self.penalty_kind
        return record


def parse_settings(items: list[str]) -> ShieldSettings:
    """``ShieldSettings`` from ``KEY=VALUE`` strings (``--shield-setting margin=0.01``); ValueError/TypeError."""
    names = {f.name: f for f in dataclasses.fields(ShieldSettings)}
    values = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in names:
            raise ValueError(f"--shield-setting {item!r} is invalid: give KEY=VALUE with KEY one of {', '.join(names)}")
        try:
            values[key] = int(text) if key == "qp_constraints" else float(text)
        except ValueError:
            raise ValueError(f"--shield-setting {item!r} is invalid: {text!r} is not a number") from None
    return ShieldSettings(**values)


def shield_training(
    shield: bool, penalty: float | None, settings: list[str], penalty_kind: str | None = None
) -> ShieldTraining | None:
    """The trainer options as a ``ShieldTraining`` (None without ``shield``); ``ValueError`` naming the option."""
    if not shield:
        if penalty is not None:
            raise ValueError(f"--shield-penalty={penalty} needs --shield (it pays for the filter's interventions)")
        if penalty_kind is not None:
            raise ValueError(f"--shield-penalty-kind={penalty_kind} needs --shield")
        if settings:
            raise ValueError(f"--shield-setting {' '.join(settings)} needs --shield")
        return None
    if penalty is not None and (not math.isfinite(penalty) or penalty < 0):
        raise ValueError(f"--shield-penalty={penalty} is invalid: must be >= 0 (0: no penalty)")
    kind = ShieldTraining.penalty_kind if penalty_kind is None else penalty_kind
    if kind not in PENALTY_KINDS:
        raise ValueError(f"--shield-penalty-kind={kind!r} is invalid: choose from {', '.join(PENALTY_KINDS)}")
    parsed = parse_settings(settings)
    weight = ShieldTraining.penalty if penalty is None else float(penalty)
    return ShieldTraining(weight, parsed, kind)


def from_record(run_config: dict | None) -> ShieldTraining | None:
    """The ``ShieldTraining`` a run's ``config.json`` says it was trained with (None: without the filter)."""
    record = (run_config or {}).get(RECORD_KEY)
    if not record:
        return None
    kind = record.get("penalty_kind", ShieldTraining.penalty_kind)
    return ShieldTraining(float(record["penalty"]), ShieldSettings(**record.get("settings", {})), kind)


def trained_with_shield(run_config: dict | None) -> bool:
    """Was the run trained with the safety filter in the loop (``config.json["shield"]``)?"""
    return bool((run_config or {}).get(RECORD_KEY))


def rollout_stats(agent_steps: float, interventions: float, change_sum: float) -> dict[str, float]:
    """``STAT_NAMES`` from counts over a rollout (NaN when it had no agent-step)."""
    if agent_steps <= 0:
        return dict.fromkeys(STAT_NAMES, math.nan)
    return {"intervention_rate": float(interventions / agent_steps), "mean_change": float(change_sum / agent_steps)}


def penalty_arg():
    """The trainers' ``--shield-penalty`` field (None: not given, so that it can be refused without --shield)."""
    from .args_cli import arg

    return arg(
        None,
        f"with --shield: reward term -W * shield_change per agent-step (0: none; default {ShieldTraining.penalty})",
        metavar="W",
    )


def penalty_kind_arg():
    """The SB3 trainer's ``--shield-penalty-kind`` field (None: not given; with --shield, ``ShieldTraining``'s)."""
    from .args_cli import arg

    return arg(
        None,
        f"with --shield: what --shield-penalty pays per agent-step, {' or '.join(PENALTY_KINDS)}: size "
        f"W * shield_change, count W per agent-step the filter changed (default {ShieldTraining.penalty_kind})",
        metavar="KIND",
    )


def setting_arg():
    """The trainers' repeatable ``--shield-setting KEY=VALUE`` field (a ``ShieldSettings`` field each)."""
    from .args_cli import arg

    return arg(
        factory=list,
        help="with --shield: a baselines.safety.ShieldSettings field as KEY=VALUE (repeatable), e.g. margin=0.01",
        metavar="KEY=VALUE",
    )
