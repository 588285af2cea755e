"""Seeded trajectories of the plain scenarios, to pin that the scenario plug-in leaves them unchanged.

``python -m tests.support.scenario_trajectory`` (from the repository root) records them into
``tests/data/scenario_trajectories_<backend>.npz``; the files in the repository were
recorded on the code before the scenario plug-in existed (commit 6074225), with both
backends (``BARSWARM_BACKEND=numpy`` for the numpy one). ``tests/barswarm_env/test_scenarios.py``
replays them and asserts bit-equal observations, rewards and poses.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

SCENARIOS = ("random", "paper_simulation", "paper_experiment")
EMBODIMENTS = ("bar", "unicycle")
STEPS = 30
N_BARS = 4
RESET_SEED, ACTION_SEED = 7, 11
DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


def fixture_path(backend: str) -> pathlib.Path:
    return DATA / f"scenario_trajectories_{backend}.npz"


def trajectory(scenario: str, embodiment: str) -> dict[str, np.ndarray]:
    """Observations (T + 1, N, obs), rewards (T, N) and poses (T + 1, N, 3) under seeded random actions."""
    from barswarm_env import barswarm_v0

    env = barswarm_v0.parallel_env(scenario=scenario, embodiment=embodiment, n_bars=N_BARS)
    obs, _ = env.reset(seed=RESET_SEED)
    uw = env.unwrapped
    agents = uw.possible_agents
    rng = np.random.default_rng(ACTION_SEED)
    o, r, p = [np.stack([obs[a] for a in agents])], [], [uw.poses]
    for _ in range(STEPS):
        act = rng.uniform(-1, 1, (N_BARS, uw.action_space(agents[0]).shape[0])).astype(np.float32)
        obs, rew, *_ = env.step({a: act[k] for k, a in enumerate(agents)})
        o.append(np.stack([obs[a] for a in agents]))
        r.append([rew[a] for a in agents])
        p.append(uw.poses)
    return {"obs": np.array(o), "reward": np.array(r), "poses": np.array(p)}


def record(path: pathlib.Path) -> None:
    out = {}
    for scenario in SCENARIOS:
        for embodiment in EMBODIMENTS:
            for name, value in trajectory(scenario, embodiment).items():
                out[f"{scenario}-{embodiment}-{name}"] = value
    np.savez_compressed(path, **out)


if __name__ == "__main__":
    from barswarm_env.snapshot import backend_name

    target = fixture_path(backend_name())
    record(target)
    print(target, file=sys.stderr)
