"""numpy's C functions called without their Python wrappers, for the numpy path's hot loop.

At the numpy path's sizes (tens of elements) a public function's Python wrapper costs as much as the work:
``np.clip``, ``np.count_nonzero`` and ``np.bincount`` end in C functions that numpy keeps in private modules.
Private names move between numpy releases, so each is taken only if it exists and gives the public function's
answer on a probe at import; otherwise the public function is used (the same values, a little slower). A new
numpy can then make the numpy path slower, never wrong or broken.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import numpy as np


def _probe_clip(fn: Callable) -> bool:
    a = np.array([-2.0, -0.5, 0.0, 0.5, 2.0, np.nan])
    lo, hi = np.array(-1.0), np.array(1.0)
    out = np.empty_like(a)
    return np.array_equal(fn(a, lo, hi), np.clip(a, lo, hi), equal_nan=True) and fn(a, lo, hi, out=out) is out


def _probe_count_nonzero(fn: Callable) -> bool:
    a = np.array([0.0, 1.5, 0.0, -2.0, np.nan])
    return int(fn(a)) == int(np.count_nonzero(a)) and int(fn(a != 0.0)) == int(np.count_nonzero(a != 0.0))


def _probe_bincount(fn: Callable) -> bool:
    x, w = np.array([0, 2, 2, 1]), np.array([0.5, 0.25, 1.0, 2.0])
    expected = np.bincount(x, w, minlength=5)
    got = fn(x, w, 5)
    return got.dtype == expected.dtype and np.array_equal(got, expected)


def checked(private: tuple[str, str], public: Callable, probe: Callable[[Callable], bool]) -> Callable:
    """``private`` = (module, name) if it imports and ``probe`` accepts it (without raising), else ``public``."""
    module, name = private
    try:
        fn = getattr(importlib.import_module(module), name)
        if probe(fn):
            return fn
    except Exception:  # a moved, renamed or changed private function: the public one
        pass
    return public


#: ``clip(a, low, high[, out=])``: the ufunc ``np.clip`` ends in (numpy >= 2).
clip = checked(("numpy._core.umath", "clip"), np.clip, _probe_clip)
#: ``count_nonzero(a)``: the C function ``np.count_nonzero(a)`` calls without an axis.
count_nonzero = checked(("numpy._core.multiarray", "count_nonzero"), np.count_nonzero, _probe_count_nonzero)
#: ``bincount(x, weights, minlength)``, positional: the C function behind ``np.bincount``.
bincount = checked(("numpy._core._multiarray_umath", "bincount"), np.bincount, _probe_bincount)
