"""Config keywords for a swarm of any size at the paper's density: the documented scaling rule.

The paper's presets fix 10 bars in a 6 m square (``paper_simulation``) and
3 bars in a 3 m one (``paper_experiment``). ``sized_kwargs(n)`` keeps the
paper's simulation density and scales what must grow with N:

* ``spawn_size = 6 sqrt(N / 10)`` m: the same number of bars per square metre;
* ``max_cycles = ceil(500 sqrt(N / 10))``, at least 500: the swarm's radius grows
  as sqrt(N) and bars move at a bounded speed, so the time to gather grows with it;
* ``aggregation_diameter = max(1, sqrt(N / 10))`` m: N bars at their rest spacing
  cover an area proportional to N, so an aggregate's diameter grows as sqrt(N);
* ``observed_neighbors = N - 1``: on the complete graph the law sums over all
  N - 1 neighbours, and an agent can act only on the neighbours its observation
  carries (with fewer slots it runs the law of a nearest-neighbours subgraph);
* ``barrier = "clearance"``: with N - 1 neighbours pulling, the paper's barrier
  b / d (on the centreline distance) lets the aggregate squeeze bars of
  thickness 2 r into contact from about 30 bars on; the barrier on the clearance
  d - 2 r keeps them apart at any N (``barswarm_env.metrics``).

Pass the result to ``barswarm_v0.parallel_env(**sized_kwargs(n), ...)``; keywords given
after it override it. ``sized_kwargs(n, scenario=...)`` scales another scenario the same
way; a scenario whose spawn does not read ``spawn_size`` (the orchards, ``uses_spawn_size``)
keeps its own spawn region, so there the rule scales everything but the spawn.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from .config import BarSwarmConfig
from .construction import SCENARIO_PRESETS
from .scenarios.registry import scenario_class

#: The paper's simulation that the rule scales: its bars and spawn square (m), and the
#: config's default episode length and aggregation threshold (m).
REFERENCE_BARS = SCENARIO_PRESETS["paper_simulation"]["n_bars"]
REFERENCE_SPAWN = SCENARIO_PRESETS["paper_simulation"]["spawn_size"]
REFERENCE_CYCLES = BarSwarmConfig.max_cycles
REFERENCE_DIAMETER = BarSwarmConfig.aggregation_diameter
#: The scenario the rule scales unless told otherwise.
SIZED_SCENARIO = "paper_simulation"


def size_factor(n_bars: int) -> float:
    """sqrt(N / 10): how the swarm's linear size grows at fixed density."""
    if isinstance(n_bars, bool) or not isinstance(n_bars, numbers.Integral) or n_bars < 2:
        raise ValueError(f"n_bars={n_bars!r} is invalid: must be an int >= 2")
    return math.sqrt(int(n_bars) / REFERENCE_BARS)


def sized_kwargs(n_bars: int, barrier: str = "clearance", scenario: str = SIZED_SCENARIO) -> dict[str, Any]:
    """Config keywords for ``n_bars`` bars at the paper's density (see the module docstring)."""
    f = size_factor(n_bars)
    n_bars = int(n_bars)  # numpy ints too, as the config accepts them
    kwargs = {
        "scenario": scenario,
        "n_bars": n_bars,
        "spawn_size": REFERENCE_SPAWN * f,
        "max_cycles": max(REFERENCE_CYCLES, math.ceil(REFERENCE_CYCLES * f)),
        "aggregation_diameter": max(REFERENCE_DIAMETER, REFERENCE_DIAMETER * f),
        "observed_neighbors": n_bars - 1,
        "barrier": barrier,
    }
    if not scenario_class(scenario).uses_spawn_size:
        del kwargs["spawn_size"]
    return kwargs
