"""The shipped learned policies, guarded: on fixed seeds their contacts and J stay where they were measured.

A physics, observation, filter or loading change that degrades ``pretrained_mlp`` (the MLP) or ``pretrained_set``
(the set policy, which ``pretrained`` loads: tests/training/test_pretrained_policy.py) fails here, in CI, instead
of in a footnote of the docs. The guard seeds
5000-5002 are used by no training (training seeds start at ``training.core.seeds.TRAIN_SEED_BLOCK / 2``),
no tuning (200-219) and no reported comparison (1000 onwards, the held-out 7000-7019).

Each case runs a policy on one env for a few guard seeds: the MLP through ``sized_kwargs(10)``
(10 bars, the 9 slots and the env it was trained with), the set policy through ``sized_kwargs(N)`` at
N = 10, 30 and 100 (where it reads its 49 trained slots of the 99), and at N = 30 also wearing the safety
filter (``+shield``). The bounds are the
values measured with the commands in ``MEASURED`` (the set policy's on 2026-12-21, the study
docs/results/2026-12-21-safe-learning.md, section "A gated set policy"; the MLP's:
docs/results/2026-12-20-mlp-training.md), loosened by
``CONTACT_TOLERANCE`` contact events over the case's episodes or ``CONTACT_SHARE`` of the measured
count if that is more (none for a filtered policy, which must also keep a positive clearance:
the filter's point) and by ``J_TOLERANCE`` of mean J reduction.
"""

import math

import pytest

from tests.support.optional import require

require("stable_baselines3")

from barswarm_env import make_config  # noqa: E402
from barswarm_env.sizing import sized_kwargs  # noqa: E402
from baselines.evaluation import evaluate, named_entry  # noqa: E402

GUARD_SEED = 5000
#: Contact events over a case's episodes allowed beyond the measured count (an unfiltered policy only):
#: this many, or this share of the measured count if that is more (the set policy touches often at N = 30).
CONTACT_TOLERANCE = 1
CONTACT_SHARE = 0.1
#: Mean J reduction allowed below the measured one.
J_TOLERANCE = 0.01

#: case -> (env keywords, policy, guard episodes, measured contact events, measured mean J reduction)
CASES = {
    "pretrained_mlp N=10": (sized_kwargs(10), "pretrained_mlp", 3, 0, 0.972),
    # the set policy's (also what "pretrained" loads), the gated one: measured on 2026-12-21
    # (docs/results/2026-12-21-safe-learning.md, "A gated set policy")
    "pretrained_set N=10": (sized_kwargs(10), "pretrained_set", 3, 0, 0.973),
    "pretrained_set N=30": (sized_kwargs(30), "pretrained_set", 2, 0, 0.987),
    "pretrained_set+shield N=30": (sized_kwargs(30), "pretrained_set+shield", 2, 0, 0.987),
    # at N = 100 (99 slots) the set policy reads its 49 trained slots, the nearest (training.sb3.slot_limit):
    # measured on 2026-12-21 (the study's section "Reading the trained slot count at N = 100")
    "pretrained_set N=100": (sized_kwargs(100), "pretrained_set", 1, 1, 0.990),
}
#: The commands that measured the bounds (seeds from GUARD_SEED, the case's number of episodes).
MEASURED = (
    "python -m baselines.evaluate --policies pretrained_mlp --sizes 10 --episodes 3 --seed 5000",
    "python -m baselines.evaluate --policies pretrained_set --sizes 10 --episodes 3 --seed 5000",
    "python -m baselines.evaluate --policies pretrained_set --sizes 30 --episodes 2 --seed 5000 [--shield]",
    "python -m baselines.evaluate --policies pretrained_set --sizes 100 --episodes 1 --seed 5000",
)


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_shipped_policy_keeps_its_contacts_and_j_on_the_guard_seeds(case):
    env_kwargs, name, episodes, measured_contacts, measured_j = CASES[case]
    seeds = range(GUARD_SEED, GUARD_SEED + episodes)
    shielded = name.endswith("+shield")
    rows = [e.row for e in evaluate([(make_config(**env_kwargs), [named_entry(name)])], seeds, keep_records=False)]
    assert len(rows) == episodes
    contacts = sum(r["collisions"] for r in rows)
    mean_j = sum(r["j_reduction"] for r in rows) / len(rows)
    slack = 0 if shielded else max(CONTACT_TOLERANCE, math.ceil(CONTACT_SHARE * measured_contacts))
    most_contacts = measured_contacts + slack
    assert contacts <= most_contacts, f"{case}: {contacts} contact events on seeds {list(seeds)}: {rows}"
    assert mean_j >= measured_j - J_TOLERANCE, f"{case}: mean J reduction {mean_j:.4f} < {measured_j} - {J_TOLERANCE}"
    if shielded:
        assert min(r["min_clearance"] for r in rows) > 0, f"{case}: the filter let two bodies touch: {rows}"
