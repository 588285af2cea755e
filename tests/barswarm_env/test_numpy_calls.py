"""numpy_calls: the private C functions give the public functions' answers, and a missing or changed one falls
back to the public function (a numpy release that moves them slows the numpy path, never breaks it)."""

import sys
import types

import numpy as np
import pytest

from barswarm_env import numpy_calls
from barswarm_env.numpy_calls import bincount, checked, clip, count_nonzero


@pytest.mark.parametrize("seed", range(5))
def test_the_calls_equal_numpys_public_functions(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=37)
    a[rng.integers(0, 37, 5)] = 0.0
    a[3] = np.nan
    lo, hi = np.array(-0.5), np.array(0.75)
    assert np.array_equal(clip(a, lo, hi), np.clip(a, lo, hi), equal_nan=True)
    out = np.empty_like(a)
    assert clip(a, lo, hi, out=out) is out and np.array_equal(out, np.clip(a, lo, hi), equal_nan=True)
    assert count_nonzero(a) == np.count_nonzero(a)
    assert count_nonzero(a > 0) == np.count_nonzero(a > 0)
    x = rng.integers(0, 9, 40)
    w = rng.normal(size=40)
    expected = np.bincount(x, w, minlength=12)
    got = bincount(x, w, 12)
    assert got.dtype == expected.dtype and np.array_equal(got, expected)


def test_a_missing_private_function_falls_back_to_the_public_one():
    assert checked(("numpy", "no_such_function_anywhere"), np.clip, numpy_calls._probe_clip) is np.clip
    assert checked(("no_such_module_anywhere", "clip"), np.clip, numpy_calls._probe_clip) is np.clip


def _new_signature(*args):
    raise TypeError("a release with another signature")


def _fake_module(monkeypatch, **functions) -> str:
    module = types.ModuleType("fake_numpy_private")
    for name, fn in functions.items():
        setattr(module, name, fn)
    monkeypatch.setitem(sys.modules, module.__name__, module)
    return module.__name__


def test_a_changed_private_function_falls_back_to_the_public_one(monkeypatch):
    name = _fake_module(monkeypatch, clip=lambda a, lo, hi, out=None: a, count_nonzero=lambda a: 0,
                        bincount=_new_signature)  # fmt: skip
    assert checked((name, "clip"), np.clip, numpy_calls._probe_clip) is np.clip
    assert checked((name, "count_nonzero"), np.count_nonzero, numpy_calls._probe_count_nonzero) is np.count_nonzero
    assert checked((name, "bincount"), np.bincount, numpy_calls._probe_bincount) is np.bincount


def test_an_agreeing_private_function_is_taken(monkeypatch):
    def agreeing(a):
        return np.count_nonzero(a)

    name = _fake_module(monkeypatch, count_nonzero=agreeing)
    assert checked((name, "count_nonzero"), np.count_nonzero, numpy_calls._probe_count_nonzero) is agreeing
