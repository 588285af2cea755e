"""Record the expert's actions on fixed observations, the oracle of ``tests/baselines/test_expert_actions.py``.

Run once on the expert before its vectorised rewrite (issue 25), from the repository root:
``python -m tests.data.record_expert_actions``. For every case of ``CASES`` it rolls the env
out from a fixed seed (``RANDOM_STEPS`` random actions first, which bring bars close to
each other and to trunks, then the expert's own, recording every ``STRIDE``-th step so that
the rollout reaches the aggregated states where step-size control and guards act), and stores the observations
(float32, as the env gives them) with the expert's float64 actions on them (before the
dict API's float32 cast) in ``tests/data/expert_actions.npz``. The test rebuilds each case's
env and policy, feeds the stored observations and compares. Re-running it on later code
would overwrite the oracle: don't.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "expert_actions.npz"
SEED = 11
#: Random actions before the expert drives (they close clearances and spread the states).
RANDOM_STEPS = 8
#: The expert drives ``STRIDE`` steps between two recorded ones (late states: near contact, aggregated).
STRIDE = 6
#: name -> (env keywords, policy name, steps recorded). ``sized(n)`` is ``sizing.sized_kwargs(n)``.
CASES = {
    "bar_n3_complete_clearance": ({"sized": 3}, "expert", 40),
    "bar_n10_complete_clearance": ({"sized": 10}, "expert", 40),
    "bar_n30_complete_clearance": ({"sized": 30}, "expert", 12),
    "bar_n10_complete_centreline": ({"sized": 10, "barrier": "centreline"}, "expert", 40),
    "bar_n10_proximity_centreline": (
        {"n_bars": 10, "spawn_size": 3.0, "topology": "proximity", "observed_neighbors": 4}, "expert", 40
    ),
    "bar_n30_proximity_clearance": (
        {"sized": 30, "topology": "proximity", "observed_neighbors": 6}, "expert", 20
    ),
    "bar_n10_dense_clearance": ({"sized": 10, "spawn_size": 2.5}, "expert", 40),
    "bar_n10_dense_centreline": ({"sized": 10, "spawn_size": 2.5, "barrier": "centreline"}, "expert", 40),
    "bar_n10_nematic": ({"sized": 10, "consensus": "nematic"}, "expert", 30),
    "bar_n10_bare": ({"sized": 10}, "expert_bare", 30),
    "bar_n10_printed": ({"sized": 10}, "printed_law", 30),
    "unicycle_n3_complete_clearance": ({"sized": 3, "embodiment": "unicycle"}, "expert", 40),
    "unicycle_n10_complete_centreline": (
        {"sized": 10, "embodiment": "unicycle", "barrier": "centreline"}, "expert", 40
    ),
    "unicycle_n10_proximity_clearance": (
        {"sized": 10, "embodiment": "unicycle", "topology": "proximity", "observed_neighbors": 4}, "expert", 30
    ),
    "orchard_aggregate_n10_bar": ({"scenario": "orchard_aggregate", "n_bars": 10}, "expert", 40),
    "orchard_aggregate_n10_proximity": (
        {"scenario": "orchard_aggregate", "n_bars": 10, "topology": "proximity", "observed_neighbors": 4}, "expert", 30
    ),
    "orchard_transit_n10_bar": ({"scenario": "orchard_transit", "n_bars": 10}, "expert", 40),
    "orchard_transit_n10_unicycle": (
        {"scenario": "orchard_transit", "n_bars": 10, "embodiment": "unicycle"}, "expert", 30
    ),
    "orchard_transit_n3_bar": ({"scenario": "orchard_transit", "n_bars": 3}, "expert", 40),
}  # fmt: skip


def env_kwargs(spec: dict) -> dict:
    """The env keywords of a case (``sized`` expanded through ``sizing.sized_kwargs``)."""
    from barswarm_env.sizing import sized_kwargs

    spec = dict(spec)
    sized = spec.pop("sized", None)
    return {**(sized_kwargs(sized) if sized else {}), "max_cycles": 10**6, **spec}


def make_case(name: str):
    """(env, policy) of case ``name``: the env unreset, the policy as ``make_policy`` builds it."""
    import warnings

    from barswarm_env import barswarm_v0
    from baselines.policies import make_policy

    spec, policy_name, _ = CASES[name]
    env = barswarm_v0.parallel_env(**env_kwargs(spec))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        policy = make_policy(policy_name, env, seed=0)
    return env, policy


def expert_actions(policy, obs: np.ndarray) -> np.ndarray:
    """The policy's float64 (N, action size) actions on stacked observations (N, obs size)."""
    from baselines.swarm_law import carry_out

    return carry_out(policy.body_velocity(obs), obs, policy.layout, policy.config, policy.settings)


def record_case(name: str) -> dict:
    import warnings

    env, policy = make_case(name)
    steps = CASES[name][2]
    rng = np.random.default_rng(SEED)
    obs_dict, _ = env.reset(seed=SEED)
    size = env.action_space(env.agents[0]).shape[0]
    obs_out, act_out = [], []
    for k in range(RANDOM_STEPS + steps * STRIDE):
        obs = np.stack([obs_dict[a] for a in env.agents])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            act = expert_actions(policy, obs)
        if k < RANDOM_STEPS or (k - RANDOM_STEPS) % STRIDE == 0:
            obs_out.append(obs)
            act_out.append(act)
        drive = act if k >= RANDOM_STEPS else rng.uniform(-1.0, 1.0, (len(obs), size))
        obs_dict, *_ = env.step(dict(zip(env.agents, drive.astype(np.float32))))
        if len(env.agents) != len(obs):
            break
    env.close()
    return {f"{name}/obs": np.asarray(obs_out, np.float32), f"{name}/actions": np.asarray(act_out)}


def main() -> None:
    arrays = {}
    for name in CASES:
        arrays.update(record_case(name))
    arrays["cases"] = np.frombuffer(json.dumps(list(CASES)).encode(), np.uint8)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
