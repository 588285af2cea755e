"""BeaconExpert: the beacon scenario's expert, the paper's law (a subclass, so that a test can tell it apart)."""

from __future__ import annotations

from baselines.swarm_law import SwarmLawPolicy


class BeaconExpert(SwarmLawPolicy):
    """The paper's law, registered as the ``beacon`` scenario's expert."""
