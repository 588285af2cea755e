"""``BoxEdgePolicy`` (``training.sb3.box_edge``) and the shipped ``pretrained_fast`` policy wearing the filter.

Oracles: a hand-made inner policy whose stretched actions are written out by hand; and the
regression guard of ``pretrained_fast+shield`` on the guard seeds 5000-5002 (used by no training
and no choice), whose values were measured with

    python -m baselines.evaluate --policies expert,pretrained_fast --shield --sizes 10 --episodes 3 --seed 5000

and must not move beyond the J tolerance of ``tests/training/test_shipped_policies.py`` (contacts: none).
"""

import json

import numpy as np
import pytest

from tests.support.optional import require

require("stable_baselines3")
require("torch")

from barswarm_env import barswarm_v0  # noqa: E402
from barswarm_env.sizing import sized_kwargs  # noqa: E402
from training.sb3.box_edge import EDGE_FILE, BoxEdgePolicy, load_threshold  # noqa: E402

GUARD_SEED, GUARD_EPISODES = 5000, 3
#: Measured on the guard seeds (the module docstring's command): mean J reduction; every episode aggregated.
MEASURED_J = 0.9715
J_TOLERANCE = 0.01
#: (proposed, expected) with threshold 0.9: a fast translation (norm 1) stretched until |sideways| = 1,
#: a slow one (norm 0.5) and a pure turn kept.
CASES = [
    ([0.6, -0.8, 0.3], [0.75, -1.0, 0.3]),
    ([0.3, 0.4, -0.5], [0.3, 0.4, -0.5]),
    ([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
]


def inner(observations):
    return {a: np.array(CASES[k][0], dtype=np.float32) for k, a in enumerate(observations)}


def env10():
    return barswarm_v0.parallel_env(**sized_kwargs(10))


def test_fast_translations_reach_the_box_edge_and_slow_ones_stay():
    out = BoxEdgePolicy(inner, 0.9, env10())({f"bar_{k}": None for k in range(len(CASES))})
    for (_, expected), action in zip(CASES, out.values()):
        np.testing.assert_allclose(action, expected, rtol=1e-6)
        assert action.dtype == np.float32


@pytest.mark.parametrize(
    "threshold, error, message",
    [(0.0, ValueError, "threshold=0.0 is invalid"), (1.5, ValueError, "threshold=1.5 is invalid"),
     (True, TypeError, "threshold=True is invalid"), ("0.9", TypeError, "threshold='0.9' is invalid")],
)  # fmt: skip
def test_bad_thresholds_are_refused(threshold, error, message):
    with pytest.raises(error, match=message):
        BoxEdgePolicy(inner, threshold, env10())


def test_an_embodiment_without_the_bars_translation_is_refused():
    env = barswarm_v0.parallel_env(**sized_kwargs(10), embodiment="unicycle")
    with pytest.raises(ValueError, match="embodiment 'unicycle' has the actions"):
        BoxEdgePolicy(inner, 0.9, env)


def test_a_missing_or_bad_threshold_file_is_named(tmp_path):
    with pytest.raises(ValueError, match=rf"{EDGE_FILE} cannot be read"):
        load_threshold(tmp_path)
    (tmp_path / EDGE_FILE).write_text(json.dumps({"threshold": -1}))
    with pytest.raises(ValueError, match=rf"{EDGE_FILE}: threshold=-1 is invalid"):
        load_threshold(tmp_path)
    (tmp_path / EDGE_FILE).write_text(json.dumps([0.9]))
    with pytest.raises(ValueError, match="must be a JSON object with a 'threshold'"):
        load_threshold(tmp_path)


def test_pretrained_fast_is_the_set_policy_stretched():
    from baselines.policies import make_policy
    from training import load_policy
    from training.pretrained_policy import PRETRAINED_FAST_DIR

    env = env10()
    obs, _ = env.reset(seed=GUARD_SEED)
    bare = load_policy(PRETRAINED_FAST_DIR, env=env)(obs)
    expected = BoxEdgePolicy(lambda o: bare, load_threshold(PRETRAINED_FAST_DIR), env)(obs)
    fast = make_policy("pretrained_fast", env)(obs)
    assert set(fast) == set(obs)
    for agent, action in fast.items():
        np.testing.assert_array_equal(action, expected[agent])


def test_pretrained_fast_wearing_the_filter_keeps_its_guarded_values():
    from baselines.evaluation.episode import run_episode
    from baselines.policies import make_policy
    from baselines.safety import shielded

    rows = []
    for seed in range(GUARD_SEED, GUARD_SEED + GUARD_EPISODES):
        env = env10()
        rows.append(run_episode(env, shielded(make_policy("pretrained_fast", env, seed), env), seed).summary)
    assert sum(r["collisions"] for r in rows) == 0  # the filter's point: no tolerance
    assert all(np.isfinite(r["time_to_aggregate"]) for r in rows)
    mean_j = float(np.mean([r["j_reduction"] for r in rows]))
    assert mean_j >= MEASURED_J - J_TOLERANCE, f"mean J reduction {mean_j:.4f} < {MEASURED_J} - {J_TOLERANCE}"
