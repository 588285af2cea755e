"""ShieldSettings: every tunable of the safety filter, with its default, once.

The filter's other numbers come from the env config (dt, contact_radius, speed, force
and torque limits, masses); these are the filter's own choices. Bad values raise
``ValueError`` / ``TypeError`` naming the field, the value and what is allowed.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class ShieldSettings:
    """Tunables of ``SafetyFilter`` (units: m, and fractions)."""

    #: Clearance (m) beyond 2 * contact_radius that the filter keeps to every observed neighbour and trunk.
    margin: float = 0.005
    #: Discrete-time barrier rate: a pair may close at most this fraction of its clearance beyond the
    #: margin in one control period (h_next >= (1 - rate) h); each bar of a pair takes half of it.
    rate: float = 0.5
    #: Constraints of the small QP per bar: the observed neighbours and trunks whose constraints are
    #: nearest to binding at the proposed action (the others are checked at the solution).
    qp_constraints: int = 6
    #: Tolerance (in normalised action units) of the QP's feasibility checks.
    tolerance: float = 1e-9

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            kind = numbers.Integral if f.name == "qp_constraints" else numbers.Real
            if isinstance(value, bool) or not isinstance(value, kind):
                raise TypeError(f"ShieldSettings.{f.name}={value!r} is invalid: must be a {kind.__name__} number")
            if not math.isfinite(value):
                raise ValueError(f"ShieldSettings.{f.name}={value!r} is invalid: must be finite")
        if self.margin < 0.0:
            raise ValueError(f"ShieldSettings.margin={self.margin!r} is invalid: must be >= 0 (m)")
        if not 0.0 < self.rate <= 1.0:
            raise ValueError(f"ShieldSettings.rate={self.rate!r} is invalid: must be in (0, 1]")
        if self.qp_constraints < 1:
            raise ValueError(f"ShieldSettings.qp_constraints={self.qp_constraints!r} is invalid: must be >= 1")
        if not self.tolerance > 0.0:
            raise ValueError(f"ShieldSettings.tolerance={self.tolerance!r} is invalid: must be > 0")
