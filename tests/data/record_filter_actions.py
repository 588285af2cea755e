"""Record the safety filter's actions on fixed states, the oracle of ``tests/baselines/safety/test_safety_kernel.py``.

Run once on the numpy filter before its compiled path (issue 22), from the repository root:
``python -m tests.data.record_filter_actions``. For every case of ``CASES`` it rolls the env out
from a fixed seed: the first ``UNFILTERED_STEPS`` steps drive the policy's own actions (for
``charge`` they bring bars into contact, so the recording holds overlaps and stopped bars too),
then the filtered ones, recording every ``STRIDE``-th step. It stores the observations (float32,
as the env gives them), the proposed actions and what ``SafetyFilter`` returned on them (the
filtered actions, ``intervened``, ``change``, ``fallback``) in ``tests/data/filter_actions.npz``.
The test rebuilds each case's env and filter, feeds the stored observations and proposals and
compares. Re-running it on later code would overwrite the oracle: don't.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "filter_actions.npz"
SEED = 7
#: Steps driven by the unfiltered proposals before the filtered rollout (close clearances, contacts).
UNFILTERED_STEPS = 4
#: Steps between two recorded ones.
STRIDE = 3
#: name -> (env keywords, policy name, steps recorded). ``sized(n)`` is ``sizing.sized_kwargs(n)``.
CASES = {
    "bar_n10_expert": ({"sized": 10}, "expert", 20),
    "bar_n10_random": ({"sized": 10}, "random", 20),
    "bar_n10_charge": ({"sized": 10}, "charge", 20),
    "bar_n10_dense_charge": ({"sized": 10, "spawn_size": 2.5}, "charge", 20),
    "bar_n10_proximity_charge": (
        {"n_bars": 10, "spawn_size": 3.0, "topology": "proximity", "observed_neighbors": 4}, "charge", 20
    ),
    "bar_n30_charge": ({"sized": 30}, "charge", 8),
    "bar_n100_random": ({"sized": 100}, "random", 3),
    "bar_n100_charge": ({"sized": 100}, "charge", 3),
    "unicycle_n10_expert": ({"sized": 10, "embodiment": "unicycle"}, "expert", 20),
    "unicycle_n10_random": ({"sized": 10, "embodiment": "unicycle"}, "random", 20),
    "unicycle_n10_charge": ({"sized": 10, "embodiment": "unicycle"}, "charge", 20),
    "orchard_transit_n10_charge": ({"scenario": "orchard_transit", "n_bars": 10}, "charge", 20),
    "orchard_transit_n10_unicycle_random": (
        {"scenario": "orchard_transit", "n_bars": 10, "embodiment": "unicycle"}, "random", 20
    ),
}  # fmt: skip
#: What the filter returns per state, recorded under ``{case}/{field}``.
RESULTS = ("actions", "intervened", "change", "fallback")


def env_kwargs(spec: dict) -> dict:
    """The env keywords of a case (``sized`` expanded through ``sizing.sized_kwargs``)."""
    from barswarm_env.sizing import sized_kwargs

    spec = dict(spec)
    sized = spec.pop("sized", None)
    return {**(sized_kwargs(sized) if sized else {}), "max_cycles": 10**6, **spec}


def make_env(name: str):
    from barswarm_env import barswarm_v0

    return barswarm_v0.parallel_env(**env_kwargs(CASES[name][0]))


def record_case(name: str) -> dict:
    import warnings

    from baselines.policies import make_policy
    from baselines.safety import SafetyFilter

    env = make_env(name)
    _, policy_name, steps = CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        policy = make_policy(policy_name, env, seed=0)
    flt = SafetyFilter(env)
    obs_dict, _ = env.reset(seed=SEED)
    out = {key: [] for key in ("obs", "proposed", *RESULTS)}
    for k in range(UNFILTERED_STEPS + steps * STRIDE):
        agents = list(obs_dict)
        obs = np.stack([obs_dict[a] for a in agents])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            proposal = policy(obs_dict)
        proposed = np.stack([np.asarray(proposal[a], dtype=float) for a in agents])
        filtered, step = flt(obs, proposed)
        if k >= UNFILTERED_STEPS and (k - UNFILTERED_STEPS) % STRIDE == 0:
            for key, value in zip(out, (obs, proposed, filtered, step.intervened, step.change, step.fallback)):
                out[key].append(value)
        drive = proposed if k < UNFILTERED_STEPS else filtered
        obs_dict, *_ = env.step({a: drive[i].astype(np.float32) for i, a in enumerate(agents)})
        if len(obs_dict) != len(agents):
            break
    env.close()
    arrays = {f"{name}/{key}": np.asarray(value) for key, value in out.items()}
    arrays[f"{name}/obs"] = arrays[f"{name}/obs"].astype(np.float32)
    return arrays


def main() -> None:
    arrays = {}
    for name in CASES:
        arrays.update(record_case(name))
        rates = (arrays[f"{name}/{key}"].mean() for key in ("intervened", "fallback"))
        print(name, "intervention and fallback rates", *rates)
    arrays["cases"] = np.frombuffer(json.dumps(list(CASES)).encode(), np.uint8)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
