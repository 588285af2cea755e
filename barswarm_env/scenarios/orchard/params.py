"""OrchardParams: the orchard scenarios' own parameters (rows of trees, trunk sensing, the goal), with defaults.

The three orchard scenarios share these fields; the config carries them as
``BarSwarmConfig.scenario_params`` and reads them as its own attributes
(``cfg.trunk_radius``). They are given as keywords of ``parallel_env(...)`` and
``make_config(...)`` like any config field, and written flat into a saved run's
``config.json`` beside the config's fields. Each field is checked as the config's are
(``field_checks``: ``ValueError`` / ``TypeError`` naming the field, the value and what
is allowed); the checks against the rest of the config are ``Orchard.check_config``'s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ...config import MAX_GAIN
from ...field_checks import check_field, positive


@dataclass(frozen=True)
class OrchardParams:
    """Parameters of the orchard scenarios (units: m)."""

    #: Tree rows (>= 2: at least one corridor), along x, row_spacing apart (m).
    orchard_rows: int = field(default=4, metadata={"int": True, "low": 2})
    trees_per_row: int = field(default=8, metadata={"int": True, "low": 1})
    row_spacing: float = field(default=3.0, metadata=positive())
    tree_spacing: float = field(default=1.5, metadata=positive())
    trunk_radius: float = field(default=0.1, metadata=positive())
    #: Uniform jitter of every trunk's x and y (m), drawn per episode.
    trunk_jitter: float = field(default=0.05, metadata={"low": 0.0})
    #: Probability that a tree is missing, drawn per episode.
    gap_probability: float = field(default=0.0, metadata={"low": 0.0, "high": 0.9})
    #: Length (m) of the free strip beyond both ends of the rows.
    headland: float = field(default=3.0, metadata=positive())
    #: Trunk slots in each observation (nearest first) and how far (m) from its segment a bar senses trunks.
    observed_trunks: int = field(default=4, metadata={"int": True, "low": 1})
    trunk_sensing_radius: float = field(default=1.0, metadata=positive())
    #: Gain of the trunk barrier in the reward and the orchard expert (0: no trunk term).
    trunk_repulsion: float = field(default=0.05, metadata={"low": 0.0, "high": MAX_GAIN})
    #: orchard_transit: radius (m) of the goal disc at the centre of the east headland.
    goal_radius: float = field(default=1.5, metadata=positive())
    #: orchard_transit: gain (m/s at most) and smoothing length (m) of the goal attraction.
    goal_attraction: float = field(default=1.0, metadata={"low": 0.0, "high": MAX_GAIN})
    goal_smoothing: float = field(default=0.5, metadata=positive())
    #: orchard_transit: weight of the offset across the rows in the goal attraction (lines the swarm up
    #: with the goal's corridor before it enters the rows).
    goal_lateral_weight: float = field(default=3.0, metadata=positive(high=MAX_GAIN))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_field(f, getattr(self, f.name), self))
