"""Both embodiments run bit for bit as before the embodiment plug-ins, and old pickles still load.

The oracle (``tests/data/trajectories.npz``, ``tests/data/pickled_envs.pkl``) was recorded by
``tests/data/record_trajectories.py`` on the code before the refactor (commit 6074225):
seeded episodes of bars and unicycles under random (partly out-of-range) and expert actions,
on both backends.
"""

from __future__ import annotations

import pathlib
import pickle
import warnings

import numpy as np
import pytest

from tests.data.record_trajectories import CASES, rollout

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def oracle():
    with np.load(DATA / "trajectories.npz") as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("source", ["random", "expert"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_trajectory_is_bit_for_bit_the_recorded_one(oracle, monkeypatch, backend, source, case):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = rollout(CASES[case], source)
    for key, value in got.items():
        expected = oracle[f"{backend}/{case}/{source}/{key}"]
        np.testing.assert_array_equal(value, expected, err_msg=f"{case} {source} {key} ({backend})")


@pytest.mark.parametrize("name", ["bar", "unicycle"])
def test_env_pickled_before_the_refactor_continues_bit_for_bit(name):
    with open(DATA / "pickled_envs.pkl", "rb") as fh:
        record = pickle.load(fh)[name]
    env = pickle.loads(record["pickle"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for act, expected in zip(record["actions"], record["obs"]):
            obs, *_ = env.step(dict(zip(env.agents, act)))
            np.testing.assert_array_equal(np.stack([obs[a] for a in env.possible_agents]), expected)
