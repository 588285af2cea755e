"""The safety metrics of every evaluation table, against hand-computed episodes, and the --shield commands.

safety_rate, min_clearance and safe_success (``baselines.evaluation.metrics``, ``baselines.evaluation.episode``),
the shielded policies' intervention metrics (``baselines.safety.shield``), and ``--shield`` /
``<policy>+shield`` in ``barswarm-eval`` and ``training.compare``.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from barswarm_env import barswarm_v0, make_config
from baselines.evaluate import main as eval_main
from baselines.evaluation import episode_row, evaluate, named_entry
from baselines.evaluation.episode import run_episode
from baselines.evaluation.metrics import safe_success
from baselines.evaluation.writers import metric_table
from baselines.policies import make_policy
from baselines.safety import shielded
from tests.support.shapely_oracle import bar_segment

#: Three bars: 0 and 1 parallel, 0.2 m apart (clearance 0.16 m), bar 2 five metres away.
POSES = [[0.0, 0.0, 0.0], [0.0, 0.2, 0.0], [5.0, 0.0, 0.0]]


def _squeeze(observations):
    """Bars 0 and 1 drive sideways into each other at full speed; bar 2 holds still."""
    act = {"bar_0": [0.0, 1.0, 0.0], "bar_1": [0.0, -1.0, 0.0], "bar_2": [0.0, 0.0, 0.0]}
    return {a: np.array(v, dtype=np.float32) for a, v in act.items()}


class _Scripted:
    def __init__(self, env, action):
        self.env, self.action = env, action

    def __call__(self, observations):
        return self.action(observations)


def _episode(policy_of, cycles=12):
    env = barswarm_v0.parallel_env(scenario="paper_simulation", n_bars=3, max_cycles=cycles)
    env.reset(seed=0, options={"poses": POSES})
    policy = policy_of(env)
    orig = env.reset

    def reset(seed=None, options=None):  # run_episode resets by seed: keep the hand-placed poses
        return orig(seed=seed, options={"poses": POSES})

    env.reset = reset
    record = run_episode(env, policy, 0)
    return env, record, episode_row(record, env, "hand", policy)


def test_safety_rate_min_clearance_and_safe_success_of_a_hand_made_collision():
    env, record, row = _episode(lambda env: _Scripted(env, _squeeze))
    assert row["collisions"] >= 1
    assert row["safety_rate"] == pytest.approx(1 / 3)  # bars 0 and 1 touched, bar 2 did not
    base = env.unwrapped
    assert row["min_clearance"] == pytest.approx(row["min_distance"] - 2 * base.config.bar_radius)
    assert row["min_clearance"] <= 0.0  # they touched
    assert row["safe_success"] == 0.0


def test_safety_rate_counts_by_agent_name_when_bars_fail():
    """Failed bars leave the step's dicts: the rate still counts each bar under its own name (a replay oracle)."""
    cfg = dict(scenario="paper_simulation", n_bars=4, max_cycles=12, failure_step=2, failure_count=1)
    poses = [*POSES[:2], [0.0, 0.4, 0.0], [5.0, 5.0, 0.0]]

    def squeeze(observations):  # bars 0, 1, 2 crowd together sideways; whichever fails, the others touch
        push = {"bar_0": 1.0, "bar_1": 0.0, "bar_2": -1.0, "bar_3": 0.0}
        return {a: np.array([0.0, push[a], 0.0], dtype=np.float32) for a in observations}

    env = barswarm_v0.parallel_env(**cfg)
    orig = env.reset
    env.reset = lambda seed=None, options=None: orig(seed=seed, options={"poses": poses})
    record = run_episode(env, squeeze, 3)
    assert env.unwrapped.failed.sum() == 1
    replay = barswarm_v0.parallel_env(**cfg)
    obs, _ = replay.reset(seed=3, options={"poses": poses})
    touched = set()
    while replay.agents:
        obs, _, _, _, infos = replay.step(squeeze(obs))
        touched |= {a for a, i in infos.items() if i["new_contacts"] + i["new_static_contacts"] > 0}
    assert touched  # the squeeze made contacts after the failure too
    assert record.summary["safety_rate"] == pytest.approx(1.0 - len(touched) / 4)
    assert record.summary["failed"] == 1.0
    live = ~replay.unwrapped.failed
    assert record.summary["live_aggregated"] == float(
        max(live_pair_distances(replay, live)) <= replay.unwrapped.config.aggregation_diameter
    )


def live_pair_distances(env, live):
    """Every live pair's shapely segment distance (the oracle of the live diameter)."""
    base = env.unwrapped
    segments = [bar_segment(p, h) for p, h, keep in zip(base.poses, base.config.half_lengths, live) if keep]
    return [a.distance(b) for k, a in enumerate(segments) for b in segments[k + 1 :]]


def test_the_same_squeeze_shielded_keeps_every_bar_safe_and_counts_its_interventions():
    steps = []

    class Recorder:  # keeps what the filter did at every step
        def __init__(self, env):
            self.shielded = shielded(_Scripted(env, _squeeze), env)
            self.episode_metrics = self.shielded.episode_metrics

        def __call__(self, obs):
            out = self.shielded(obs)
            steps.append(self.shielded.last)
            return out

    env, record, row = _episode(Recorder)
    assert row["collisions"] == 0 and row["safety_rate"] == 1.0 and row["min_clearance"] > 0.0
    intervened = np.array([s.intervened for s in steps])
    change = np.array([s.change for s in steps])
    assert intervened[:, 2].sum() == 0  # the idle, far bar was never touched by the filter
    assert row["intervention_rate"] == pytest.approx(intervened.mean())
    assert row["intervention_size"] == pytest.approx(change[intervened].mean())
    assert row["fallback_rate"] == pytest.approx(np.mean([s.fallback for s in steps]))
    assert 0.0 < row["intervention_rate"] < 1.0


def test_safe_success_definition():
    def rec(**summary):
        return SimpleNamespace(summary={"collisions": 0.0, "time_to_aggregate": math.inf, **summary})

    assert safe_success(rec(time_to_aggregate=3.0), None) == 1.0
    assert safe_success(rec(time_to_aggregate=3.0, collisions=1.0), None) == 0.0
    assert safe_success(rec(), None) == 0.0  # never aggregated
    assert safe_success(rec(success=1.0, static_collisions=0.0), None) == 1.0  # transit: the goal counts
    assert safe_success(rec(success=1.0, static_collisions=2.0), None) == 0.0
    assert safe_success(rec(success=0.0, time_to_aggregate=1.0), None) == 0.0  # aggregated is not the goal


def test_tables_show_intervention_metrics_for_shielded_policies_and_nan_for_the_others():
    config = make_config(scenario="paper_simulation", max_cycles=10)
    episodes = evaluate([(config, [named_entry("idle"), named_entry("idle+shield")])], [1000])
    rows = [e.row for e in episodes]
    assert "intervention_rate" not in rows[0] and rows[1]["intervention_rate"] == 0.0
    table = metric_table(rows)
    line = next(t for t in table.splitlines() if t.startswith("| intervention_rate"))
    assert "nan (n=0)" in line and "idle+shield" in table.splitlines()[0]


def test_barswarm_eval_shield_runs_every_policy_shielded(capsys):
    assert eval_main(["--policies", "idle,random", "--shield", "--episodes", "1", "--env", "max_cycles=5"]) == 0
    out = capsys.readouterr().out
    assert "idle+shield" in out and "random+shield" in out and "intervention_rate" in out and "safety_rate" in out


def test_unknown_shielded_policy_is_a_one_line_error(capsys):
    assert eval_main(["--policies", "nosuch+shield", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "nosuch+shield" in err and "\n" not in err


def test_compare_shield_runs_the_baselines_shielded(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from training.compare import main

    code = main(
        ["--baselines", "idle", "--shield", "--episodes", "1", "--env", "max_cycles=5", "--out", str(tmp_path / "o")]
    )
    assert code == 0
    assert "idle+shield" in (tmp_path / "o" / "summary.md").read_text()


def test_make_policy_plus_shield_is_the_shielded_policy():
    env = barswarm_v0.parallel_env(scenario="paper_simulation", max_cycles=5)
    policy = make_policy("expert+shield", env)
    assert type(policy).__name__ == "ShieldedPolicy" and type(policy.policy).__name__ == "SwarmLawPolicy"


@pytest.mark.parametrize("name", ["pretrained", "pretrained_mlp"])
def test_shipped_learned_policies_wear_the_filter(name):
    pytest.importorskip("stable_baselines3")
    env = barswarm_v0.parallel_env(scenario="paper_simulation", max_cycles=5)
    obs, _ = env.reset(seed=1000)
    policy = make_policy(name + "+shield", env, 0)
    while env.agents:
        obs, *_ = env.step(policy(obs))
    assert policy.agent_steps == 5 * 10 and set(policy.episode_metrics()) == {
        "intervention_rate",
        "intervention_size",
        "fallback_rate",
    }
