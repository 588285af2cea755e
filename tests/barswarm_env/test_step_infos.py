"""Tests for the tables ``step`` returns (infos, terminations, truncations) against a straightforward build.

Oracle: a per-agent reference written here from the step's contact arrays (``swarm.new_contacts``,
``swarm.new_static_contacts``) and its episode counters, on orchard episodes where bars hit each other and
the trunks; the counts it reads are checked against the episode's totals (``collisions``,
``static_collisions``), so that the reference does not just echo the env. ``step`` builds these tables
on shortcuts (template copies when no contact happened, the live bars' rows when bars failed); the
reference builds every entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from barswarm_env import barswarm_v0

#: A crowded orchard: bars scattered among 3 x 6 trunks, driven at full speed so that they hit both.
CROWDED = {"scenario": "orchard_aggregate", "n_bars": 10, "orchard_rows": 3, "trees_per_row": 6, "max_cycles": 200}
CASES = [
    pytest.param(CROWDED, id="orchard"),
    pytest.param({**CROWDED, "topology": "proximity"}, id="orchard-proximity"),
    pytest.param({**CROWDED, "failure_step": 60, "failure_count": 3}, id="orchard-failures"),
]


def reference_tables(base, agents: list[str], truncated: bool, terminated: set[str]):
    """(terminations, truncations, infos) of the live ``agents``, entry by entry."""
    new, static = base.swarm.new_contacts, base.swarm.new_static_contacts
    infos = {}
    for a in agents:
        k = base.possible_agents.index(a)
        infos[a] = {"new_contacts": int(new[k]), "new_static_contacts": int(static[k])}
    return {a: a in terminated for a in agents}, {a: truncated for a in agents}, infos


def full_speed(rng, agents):
    """Random actions at the edges of the action space (+-1 on each component): bars collide often."""
    return {a: rng.choice([-1.0, 1.0], 3).astype(np.float32) for a in agents}


@pytest.mark.parametrize("kwargs", CASES)
def test_step_tables_equal_a_reference_build_on_an_orchard_with_contacts(kwargs):
    env = barswarm_v0.parallel_env(**kwargs)
    base = env.unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    seen = {"bar": 0, "static": 0, "none": 0, "failed": 0}
    sums = np.zeros(2, dtype=np.int64)
    for t in range(kwargs["max_cycles"]):
        agents = list(env.agents)
        before = set(np.flatnonzero(base.failed).tolist())
        _, rewards, terms, truncs, infos = env.step(full_speed(rng, agents))
        dead = {base.possible_agents[k] for k in np.flatnonzero(base.failed) if k not in before}
        want = reference_tables(base, agents, t == kwargs["max_cycles"] - 1, dead)
        assert (terms, truncs, infos) == want
        assert list(infos) == list(terms) == list(truncs) == list(rewards) == agents  # the live agents, in order
        for table in (terms, truncs):
            assert all(type(v) is bool for v in table.values())
        assert all(type(v) is int for info in infos.values() for v in info.values())
        assert len({id(i) for i in infos.values()}) == len(infos)
        counts = np.array([[i["new_contacts"], i["new_static_contacts"]] for i in infos.values()]).sum(axis=0)
        sums += counts
        seen["bar"] += bool(counts[0])
        seen["static"] += bool(counts[1])
        seen["none"] += not counts.any()
        seen["failed"] += len(agents) < base.config.n_bars
    metrics = base.swarm_metrics()
    if "failure_count" not in kwargs:  # failed bars' later contacts are not in the live agents' infos
        assert sums[0] == 2 * metrics["collisions"] and sums[1] == metrics["static_collisions"]
    # the episode went through every path the step builds its infos on
    assert seen["bar"] > 0 and seen["static"] > 0 and seen["none"] > 0, seen
    if "failure_count" in kwargs:
        assert seen["failed"] > 0, seen
