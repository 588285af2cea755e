"""BeaconParams: where the beacon stands (m) and how far from it the swarm counts as arrived."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from barswarm_env.field_checks import check_field, positive


@dataclass(frozen=True)
class BeaconParams:
    beacon_x: float = field(default=1.0, metadata={"low": -100.0, "high": 100.0})
    beacon_y: float = field(default=0.0, metadata={"low": -100.0, "high": 100.0})
    #: The swarm's centroid within this distance (m) of the beacon: arrived.
    arrival_radius: float = field(default=0.5, metadata=positive())

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_field(f, getattr(self, f.name), self))
