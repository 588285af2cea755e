"""Record the seeded trajectories that ``tests/barswarm_env/test_embodiment_oracle.py`` compares against.

Run once on the code before the embodiment plug-in refactor (commit 6074225), from the
repository root: ``python -m tests.data.record_trajectories``. It writes
``tests/data/trajectories.npz`` (rewards, states and swarm metrics of every case, both
backends, and a sha256 digest of the observations) and ``tests/data/pickled_envs.pkl``
(envs pickled mid-episode, with the steps that follow). Re-running it on later code would overwrite the oracle: don't.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import pickle
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
#: name -> env keywords. The expert and random actions both run on every case.
CASES = {
    "bar": {"n_bars": 5, "spawn_size": 3.0},
    "bar_proximity": {"n_bars": 6, "spawn_size": 3.0, "topology": "proximity", "observed_neighbors": 3},
    "unicycle": {"n_bars": 4, "spawn_size": 3.0, "embodiment": "unicycle"},
    "unicycle_paper": {"scenario": "paper_simulation", "embodiment": "unicycle", "n_bars": 4},
}
STEPS = 40
SEED = 7
METRICS = ("lyapunov", "diameter", "min_distance", "collisions", "polar_order", "pair_spacing_error")


def actions_for(env, source, rng, expert, obs):
    base = env.unwrapped
    if source == "expert":
        return expert(obs)
    size = base.action_space(base.possible_agents[0]).shape[0]
    act = rng.uniform(-1.2, 1.2, (len(base.agents), size)).astype(np.float32)
    return dict(zip(base.agents, act))


def rollout(kwargs, source):
    from barswarm_env import barswarm_v0
    from baselines.swarm_law import ExpertSettings, SwarmLawPolicy

    env = barswarm_v0.parallel_env(**kwargs)
    # The recording predates the unicycle expert's feed-forward cap (``endpoint_speed_share``, added
    # after it); with an infinite share the cap divides by 1.0 and the expert is the recorded one bit for bit.
    uncapped = {"endpoint_speed_share": float("inf")} if hasattr(ExpertSettings, "endpoint_speed_share") else {}
    expert = SwarmLawPolicy(env, ExpertSettings(**uncapped))
    rng = np.random.default_rng(SEED)
    obs, _ = env.reset(seed=SEED)
    out = {"obs": [], "reward": [], "state": [], "metrics": [], "actions": []}
    for _ in range(STEPS):
        act = actions_for(env, source, rng, expert, obs)
        out["actions"].append(np.stack([act[a] for a in env.agents]))
        obs, rew, *_ = env.step(act)
        base = env.unwrapped
        out["obs"].append(np.stack([obs[a] for a in base.possible_agents]))
        out["reward"].append([rew[a] for a in base.possible_agents])
        out["state"].append(base.state())
        m = base.swarm_metrics()
        out["metrics"].append([m.get(k, np.nan) for k in METRICS])
    arrays = {k: np.asarray(v) for k, v in out.items()}
    arrays["obs"] = obs_digest(arrays["obs"])  # bit for bit, without storing every observation
    return arrays


def obs_digest(obs: np.ndarray) -> np.ndarray:
    """sha256 of the float32 observation bytes, as a uint8 array (what the test compares)."""
    return np.frombuffer(hashlib.sha256(np.ascontiguousarray(obs, dtype=np.float32).tobytes()).digest(), np.uint8)


def record_backend() -> dict:
    arrays = {}
    for name, kwargs in CASES.items():
        for source in ("random", "expert"):
            for key, value in rollout(kwargs, source).items():
                arrays[f"{name}/{source}/{key}"] = value
    return arrays


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--backend-worker":
        out = pathlib.Path(sys.argv[2])
        np.savez_compressed(out, **record_backend())
        return
    arrays = {}
    for backend in ("numba", "numpy"):
        tmp = HERE / f"_tmp_{backend}.npz"
        env = {**os.environ, "BARSWARM_BACKEND": backend}
        subprocess.run(
            [sys.executable, "-m", "tests.data.record_trajectories", "--backend-worker", str(tmp)], check=True, env=env
        )
        with np.load(tmp) as data:
            arrays.update({f"{backend}/{k}": data[k] for k in data.files})
        tmp.unlink()
    np.savez_compressed(HERE / "trajectories.npz", **arrays)
    record_pickles()


def record_pickles() -> None:
    """Envs pickled after 10 random steps, with the observations of the 10 steps that follow."""
    from barswarm_env import barswarm_v0

    records = {}
    for name in ("bar", "unicycle"):
        env = barswarm_v0.parallel_env(**CASES[name])
        rng = np.random.default_rng(SEED)
        env.reset(seed=SEED)
        for _ in range(10):
            env.step(actions_for(env, "random", rng, None, None))
        blob = pickle.dumps(env.unwrapped)
        follow, after = [], []
        for _ in range(10):
            act = actions_for(env, "random", rng, None, None)
            follow.append(np.stack([act[a] for a in env.agents]))
            obs, *_ = env.step(act)
            after.append(np.stack([obs[a] for a in env.agents]))
        records[name] = {"pickle": blob, "actions": np.array(follow), "obs": np.array(after)}
    with open(HERE / "pickled_envs.pkl", "wb") as fh:
        pickle.dump(records, fh)


if __name__ == "__main__":
    main()
