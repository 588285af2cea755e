"""The safety filter's compiled path (``baselines.safety.kernel``) against its numpy reference and recorded actions.

``tests/data/filter_actions.npz`` (``tests/data/record_filter_actions.py``) holds states of bar,
unicycle and orchard rollouts (expert, random and the adversarial ``charge``; N = 10, 30, 100;
overlaps and stopped bars included) with the actions ``SafetyFilter`` returned on them before it
had a compiled path. Both paths (``BARSWARM_BACKEND=numpy`` and numba) run on them again and must
give the same filtered actions, changes, interventions and fallbacks; on random proposals over the
same states the two paths agree with each other; the compiled QP agrees with ``qp.min_change``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from barswarm_env import kernels
from baselines.safety import SafetyFilter, kernel
from baselines.safety.qp import min_change
from tests.data import record_filter_actions as record

DATA = np.load(record.OUT)
CASES = json.loads(DATA["cases"].tobytes().decode())
BACKENDS = [
    "numpy",
    pytest.param("numba", marks=pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")),
]
#: The QP accepts points within ``ShieldSettings.tolerance`` (1e-9) of its constraints, so two roundings of the
#: same conditions may settle a few tolerances apart.
ATOL = 1e-8
needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


def _filter(name, backend, monkeypatch):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env = record.make_env(name)
    flt = SafetyFilter(env)
    assert flt.compiled == (backend == "numba")
    return env, flt


def test_recording_covers_the_issue_cases():
    assert set(CASES) == set(record.CASES)
    assert any(n.startswith("unicycle") and n.endswith("charge") for n in CASES)
    assert any(n.startswith("orchard") for n in CASES) and any("n100" in n for n in CASES)
    assert record.OUT.stat().st_size < 2e6
    # the recording exercises what the kernel must reproduce: changed actions and safe stops
    assert DATA["bar_n10_charge/intervened"].mean() > 0.5
    assert DATA["bar_n10_dense_charge/fallback"].any() and DATA["unicycle_n10_charge/fallback"].any()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(record.CASES))
def test_filtered_actions_equal_recorded(name, backend, monkeypatch):
    env, flt = _filter(name, backend, monkeypatch)
    for k, obs in enumerate(DATA[f"{name}/obs"]):
        actions, step = flt(obs, DATA[f"{name}/proposed"][k])
        np.testing.assert_allclose(actions, DATA[f"{name}/actions"][k], rtol=0, atol=ATOL)
        np.testing.assert_allclose(step.change, DATA[f"{name}/change"][k], rtol=0, atol=ATOL)
        np.testing.assert_array_equal(step.intervened, DATA[f"{name}/intervened"][k])
        np.testing.assert_array_equal(step.fallback, DATA[f"{name}/fallback"][k])
    env.close()


@needs_numba
@pytest.mark.parametrize("name", ["bar_n10_dense_charge", "bar_n30_charge", "unicycle_n10_charge"])
def test_compiled_and_numpy_paths_agree_on_random_proposals(name, monkeypatch):
    """Proposals anywhere in (and beyond) the box on the recorded states: both paths give the same twists."""
    _, flt = _filter(name, "numba", monkeypatch)
    rng = np.random.default_rng(5)
    for obs in DATA[f"{name}/obs"]:
        obs = obs.astype(float)
        proposed = rng.uniform(-1.3, 1.3, (len(obs), 3))
        x, step = flt.filter_twist(obs, proposed)
        x_ref, ref = flt.filter_twist_numpy(obs, proposed)
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=ATOL)
        np.testing.assert_allclose(step.change, ref.change, rtol=0, atol=ATOL)
        np.testing.assert_array_equal(step.intervened, ref.intervened)
        np.testing.assert_array_equal(step.fallback, ref.fallback)
        assert np.all(np.abs(x) <= 1.0)


def test_compiled_qp_equals_min_change_on_random_problems():
    """``kernel._min_change`` (one problem) against ``qp.min_change`` (vectorised), feasible or not."""
    rng = np.random.default_rng(8)
    rows, n_c = 60, 8
    x0 = rng.uniform(-1, 1, (rows, 3))
    g = rng.normal(size=(rows, n_c, 3))
    g[::7, 2] = g[::7, 1]  # repeated constraints (a dependent active set)
    b = np.einsum("rcj,rj->rc", g, rng.uniform(-0.5, 0.5, (rows, 3))) + rng.uniform(-0.5, 0.6, (rows, n_c))
    x_ref, ok_ref = min_change(x0, g, b)
    assert ok_ref.any() and not ok_ref.all()
    for r in range(rows):
        x = np.empty(3)
        ok = kernel._min_change(x0[r], g[r].copy(), b[r].copy(), n_c, 1e-9, x)
        assert ok == ok_ref[r]
        np.testing.assert_allclose(x, x_ref[r], rtol=0, atol=ATOL)
