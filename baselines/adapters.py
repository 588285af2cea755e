"""Expert adapters: how the law's body-frame bar velocity becomes one embodiment's action.

The expert (``swarm_law.SwarmLawPolicy``) computes a velocity for each bar; an adapter turns it
into the embodiment's action and says how much the body slows and lags the law. ``ExpertAdapter``
is the protocol, ``BarExpert`` the bars' adapter; ``adapter_registry`` finds an embodiment's.
"""

from __future__ import annotations

import numpy as np

from barswarm_env.actions import body_velocity_to_action


class ExpertAdapter:
    """How the law's body-frame bar velocity becomes one embodiment's action (registered by embodiment name).

    ``settings`` is the expert's ``swarm_law.ExpertSettings``, not imported here, even for
    annotations: ``swarm_law`` imports the adapter registry, which imports this module.
    """

    def law_gain(self, settings) -> float:
        """Factor the bar-level law is slowed by for this body (any positive gain is still descent on J)."""
        return 1.0

    def guard_lag(self, settings) -> float:
        """Seconds the body lags behind a command, added to the clearance guard's horizon."""
        return 0.0

    def actions(self, velocity, obs, layout, config, settings) -> np.ndarray:
        """Normalised (N, action size) actions executing body-frame velocities (N, 3)."""
        raise NotImplementedError


class BarExpert(ExpertAdapter):
    """Bars: the velocity is the action, normalised by max_speed and max_turn_rate."""

    def actions(self, velocity, obs, layout, config, settings) -> np.ndarray:
        return body_velocity_to_action(velocity, config)
