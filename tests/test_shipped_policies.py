"""The shipped learned policies, guarded: on fixed seeds their contacts and J stay where they were measured.

A physics, observation or loading change that degrades ``pretrained`` or ``pretrained_set``
fails here, in CI, instead of in a footnote of the docs. The guard seeds 5000-5002 are used
by no training (training seeds start at ``training.core.seeds.TRAIN_SEED_BLOCK / 2``), no tuning
and no reported comparison (those start at 1000 and report 20 seeds or fewer). The bounds
are the values measured on 2026-12-20 with
``python -m baselines.evaluate --policies pretrained,pretrained_set --episodes 3 --seed 5000``
(0 contacts in all six episodes; mean J reduction 0.965 and 0.977), loosened by one
contact per policy and 0.01 of J reduction.
"""

import pytest

from tests.optional import require

require("stable_baselines3")

from barswarm_env import make_config  # noqa: E402
from baselines.evaluation import evaluate, named_entry  # noqa: E402

GUARD_SEEDS = range(5000, 5003)
#: policy -> (most contact events over the guard episodes, least mean J reduction)
BOUNDS = {"pretrained": (1, 0.955), "pretrained_set": (1, 0.967)}


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_a_shipped_policy_keeps_its_contacts_and_j_on_the_guard_seeds(name):
    config = make_config(scenario="paper_simulation")
    episodes = evaluate([(config, [named_entry(name)])], GUARD_SEEDS, keep_records=False)
    rows = [e.row for e in episodes]
    assert len(rows) == len(GUARD_SEEDS)
    most_contacts, least_j = BOUNDS[name]
    contacts = sum(r["collisions"] for r in rows)
    mean_j = sum(r["j_reduction"] for r in rows) / len(rows)
    assert contacts <= most_contacts, f"{name}: {contacts} contact events on seeds {list(GUARD_SEEDS)}: {rows}"
    assert mean_j >= least_j, f"{name}: mean J reduction {mean_j:.4f} < {least_j} on seeds {list(GUARD_SEEDS)}"
