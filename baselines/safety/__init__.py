"""A decentralised safety filter on exact segment distances, for any barswarm policy (docs/safety-filter.md).

* ``settings.ShieldSettings``: the filter's tunables (margin, barrier rate, QP size);
* ``barrier``: one discrete-time barrier condition per observed neighbour and trunk;
* ``qp``: the per-bar minimal-change QP over 3 variables, exact, vectorised over all bars;
* ``kernel``: the conditions and the QP of every bar in one compiled (numba) loop;
* ``bodies``: each embodiment's action to and from the bar's twist (bar, unicycle);
* ``filter.SafetyFilter``: observations and proposed actions -> filtered actions;
* ``shield.shielded``: the policy wrapper and its intervention metrics;
* ``env_wrapper.ShieldedEnv``: an env whose actions are filtered before the physics (training);
* ``charge.ChargePolicy``: the adversarial test policy (``charge``).
"""

from .env_wrapper import ShieldedEnv
from .filter import FilterStep, SafetyFilter
from .settings import ShieldSettings
from .shield import SHIELD_METRICS, ShieldedPolicy, shielded

__all__ = [
    "SHIELD_METRICS",
    "FilterStep",
    "SafetyFilter",
    "ShieldSettings",
    "ShieldedEnv",
    "ShieldedPolicy",
    "shielded",
]
