"""The numpy step's pair distances: ``geometry.segment_closest``'s distance, bit for bit, in few numpy calls.

At N = 10 on the complete graph a batch is 45 pairs, so a numpy call's overhead (about a microsecond) is
most of the cost: every stage below is one call over stacked contiguous rows, into buffers a ``PairPlan``
keeps, with ``take`` instead of fancy indexing. The operations on each element are ``segment_closest``'s,
in its order (a - b computed as a + (-b) or -(b - a) where that saves a call: the same floats, as IEEE
negation and rounding are symmetric; only a NaN's sign bit may differ).

``bar_ends`` tabulates each bar's D = 2 h u and A = p - h u once; ``ends_distance`` reads the pairs' columns.
"""

from __future__ import annotations

import functools

import numpy as np

try:  # clip: the ufunc np.clip ends in (numpy >= 2), called without np.clip's Python wrappers: the same values
    from numpy._core.umath import clip
except ImportError:  # pragma: no cover - numpy 1.x
    clip = np.clip

#: The slots of ``ends_distance``'s work array, each a (2, P) block (x then y): the bars' D = 2 h u and
#: A = p - h u (``bar_ends``), then R = A_i - A_j and its negation N = A_j - A_i; the A slots are then
#: overwritten by D_j - R (as D_j + N) and R + D_i.
_D_I, _D_J, _A_I, _A_J, _R, _N = range(6)
_DJ_MINUS_R, _R_PLUS_DI = _A_I, _A_J
_SLOTS = 6
#: The rows of the dot products (a . b of two slots) and the four cross products (a x b) of the crossing
#: test, all from one product of two gathers of the work array: l_ii, l_jj, then the four numerators of the
#: candidates' parameters (-r_i, l_ij - r_i, r_j, r_j + l_ij: the second and fourth are filled in from the
#: first and third), the factors r_i and -r_j of the squared distances' linear terms, l_ij, r_r.
_L_II, _NUM, _LINEAR, _L_IJ, _R_R, _CROSS = 0, slice(2, 6), slice(6, 8), 8, 9, slice(10, 14)
_DOT_LEFT = (_D_I, _D_J, _N, _D_I, _R, _D_I, _R, _N, _D_I, _R)
_DOT_RIGHT = (_D_I, _D_J, _D_I, _D_I, _D_J, _D_I, _D_I, _D_J, _D_J, _R)
#: The crosses: D_i x R (-o_1), D_i x (D_j - R) (o_2), R x D_j (-o_3), D_j x (R + D_i) (o_4).
_LEFT = np.array(_DOT_LEFT + (_D_I, _D_I, _R, _D_J))
_RIGHT = np.array(_DOT_RIGHT + (_R, _DJ_MINUS_R, _D_J, _R_PLUS_DI))
#: The right factors' component: x, y for the dots and y, x for the crosses (so that the product's two rows
#: are a_x b_x, a_y b_y and a_x b_y, a_y b_x).
_RIGHT_COMPONENT = np.array(((0,) * len(_DOT_LEFT) + (1,) * 4, (1,) * len(_DOT_LEFT) + (0,) * 4))
_ROWS = len(_LEFT)
#: (kind, which bar) of the work slots in ``bar_ends``'s table: D_i, D_j, A_i, A_j, then two spare slots
#: (R and N, computed; they gather the spare kind).
_SLOT_KIND = np.array((0, 0, 1, 1, 2, 2))
_SLOT_BAR = np.array((0, 1, 0, 1, 0, 1))
#: The fixed halves of the candidates: t = 0, 1 (candidates 0 and 1) and u = 0, 1 (candidates 2 and 3).
_ENDS = np.array(((0.0,), (1.0,)))
_ZERO, _ONE = np.zeros(()), np.ones(())  # clip's bounds as arrays: the same values, a cheaper call


def bar_ends(p, u, h, twice_h=None) -> np.ndarray:
    """(3, 2, M): of each bar, D = 2 h u, A = p - h u (end A) and a spare row, each x then y.

    ``p`` and ``u`` are (2, M) (components first), ``h`` (M,) or a scalar (``twice_h``: 2.0 * h, if the caller
    keeps it); ``ends_distance`` reads pairs of these columns (the same floats as ``segment_closest``'s).
    """
    table = np.empty((3,) + np.shape(p))
    np.multiply(2.0 * h if twice_h is None else twice_h, u, out=table[0])
    np.multiply(h, u, out=table[1])
    np.subtract(p, table[1], out=table[1])
    return table


class PairPlan:
    """The flat indices ``ends_distance`` gathers with, for the pairs (i[k], j[k]) of N bars, and its buffers.

    Built once per edge list (the numpy backend keeps the complete graph's): the pairs' columns of
    ``bar_ends``'s table as the (6, 2, P) work array, the work array's factors of the dot and cross products
    as (2, 14, P) arrays, and the buffers every stage writes into (so a plan serves one caller at a time).
    """

    def __init__(self, i, j, n: int):
        p = self.n_pairs = len(i)
        bars = np.array((i, j))[_SLOT_BAR]  # (6, P)
        self.ends = (((2 * _SLOT_KIND)[:, None, None] + np.arange(2)[None, :, None]) * n + bars[:, None, :])
        self.ends = self.ends.reshape(-1)
        self.pairs, self.left, self.right = _factor_indices(p) if p <= FACTOR_CACHE_PAIRS else _factors(p)
        self.work = np.empty((_SLOTS, 2, p))
        self.left_f, self.right_f = np.empty((2, _ROWS, p)), np.empty((2, _ROWS, p))
        self.prod = np.empty((2, _ROWS, p))
        self.cand = np.empty((2, 4, p))  # (t, u) of the four candidates, the fixed halves written once
        self.cand.reshape(4, 2, p)[0::3] = _ENDS
        self.terms = np.empty((4, 4, p))  # t t l_ii, u u l_jj, 2 t r_i, 2 u (-r_j) of each candidate
        self.twice = np.empty((2, 4, p))
        self.sq = np.empty((4, p))
        self.pick = np.empty(p, dtype=np.intp)
        self.nan = np.empty((4, p), dtype=bool)
        self.tu = np.empty((2, p))
        self.step = np.empty((2, 2, p))
        self.w = np.empty((2, p))


#: Up to this many pairs ``PairPlan`` keeps the factors' indices of a batch size (the proximity graph's
#: edge count changes every step, within a few sizes at small N; at most 64 sizes, about 15 MB); larger
#: batches build theirs.
FACTOR_CACHE_PAIRS = 512


def _factors(p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arange(P), the left factors' and the right factors' flat indices into a (6, 2, P) work array)."""
    pairs = np.arange(p)
    left = ((2 * _LEFT + np.arange(2)[:, None])[..., None] * p + pairs).reshape(-1)
    right = ((2 * _RIGHT + _RIGHT_COMPONENT)[..., None] * p + pairs).reshape(-1)
    return pairs, left, right


_factor_indices = functools.lru_cache(maxsize=64)(_factors)


def ends_distance(table: np.ndarray, plan: PairPlan) -> np.ndarray:
    """``segment_closest``'s distance of ``plan``'s pairs (bit for bit) from ``bar_ends``'s table of the bars.

    About 30 numpy calls per batch: the gather, R and N and the crossing test's two sums in two calls, the
    dot and cross products in one product of two gathers, the candidates' parameters in one addition, one
    division and one clip, their squared distances on (4, P) rows, the first least by ``argmin``.
    """
    n, work, cand, terms, sq = plan.n_pairs, plan.work, plan.cand, plan.terms, plan.sq
    flat_work = work.reshape(-1)
    table.reshape(-1).take(plan.ends, out=flat_work)  # D_i, D_j, A_i, A_j and two spare slots
    np.subtract(work[_A_I : _A_J + 1], work[_A_J : _A_I - 1 : -1], out=work[_R : _N + 1])  # R, N = -R
    np.add(work[_D_J :: -1], work[_N : _R - 1 : -1], out=work[_DJ_MINUS_R : _R_PLUS_DI + 1])  # D_j + N, D_i + R
    flat_work.take(plan.left, out=plan.left_f.reshape(-1))
    flat_work.take(plan.right, out=plan.right_f.reshape(-1))
    prod = np.multiply(plan.left_f, plan.right_f, out=plan.prod)  # (2, 14, P)
    dots = prod[0, :_CROSS.start]
    np.add(dots, prod[1, :_CROSS.start], out=dots)  # the x terms plus the y terms
    num = dots[_NUM]
    np.add(num[0::2], dots[_L_IJ], out=num[1::2])  # l_ij - r_i as -r_i + l_ij, r_j + l_ij
    # the candidates (t, u) of segment_closest, one per column: (0, u_0), (1, u_1), (t_2, 0), (t_3, 1)
    free = cand.reshape(4, 2, n)[1:3]  # t of 2, 3; u of 0, 1
    l_ii_jj = dots[_L_II : _L_II + 2, None]
    np.divide(num.reshape(2, 2, n), l_ii_jj, out=free)
    clip(free, _ZERO, _ONE, out=free)
    # _sq's terms: r_r + t t l_ii + u u l_jj + 2 t r_i - 2 u r_j - 2 t u l_ij, left to right
    square = terms[0:2]
    np.multiply(cand, cand, out=square)
    np.multiply(square, l_ii_jj, out=square)
    twice = np.add(cand, cand, out=plan.twice)  # 2 t, 2 u (exactly 2 * t, 2 * u)
    np.multiply(twice, dots[_LINEAR, None], out=terms[2:4])  # 2 t r_i, 2 u (-r_j)
    mixed = np.multiply(twice[0], cand[1], out=twice[0])  # 2 t u (2 t is not needed again)
    np.multiply(mixed, dots[_L_IJ], out=mixed)
    np.add(dots[_R_R], terms[0], out=sq)
    for term in terms[1:]:
        np.add(sq, term, out=sq)
    np.subtract(sq, mixed, out=sq)
    pick = sq.argmin(axis=0, out=plan.pick)  # the first least (as segment_closest's strict comparisons pick)
    if np.count_nonzero(np.isnan(sq, out=plan.nan)):  # argmin takes a NaN for the least; segment_closest's rule not
        pick = _first_least_with_nan(sq)
    np.multiply(pick, n, out=pick)
    np.add(pick, plan.pairs, out=pick)
    tu = cand.reshape(2, -1).take(pick, axis=1, out=plan.tu)
    step = np.multiply(tu[:, None], work[_D_I : _D_J + 1], out=plan.step)  # t D_i, u D_j
    w = np.add(work[_R], step[0], out=plan.w)  # R + t D_i
    np.subtract(w, step[1], out=w)
    d = np.hypot(w[0], w[1])
    # crossing bars: d = 0 (segment_closest's o_1 o_2 < 0 and o_3 o_4 < 0, with o_1 and o_3 negated)
    cross = prod[0, _CROSS]
    np.subtract(cross, prod[1, _CROSS], out=cross)
    both = np.multiply(cross[0::2], cross[1::2], out=cross[0::2])
    d[np.minimum(both[0], both[1], out=both[0]) > 0] = 0.0
    return d


def _first_least_with_nan(sq: np.ndarray) -> np.ndarray:
    """Per column, the candidate segment_closest picks: candidate 0 unless a later one compares less."""
    pick, best = np.zeros(sq.shape[1], dtype=np.intp), sq[0]
    for c in range(1, len(sq)):
        better = sq[c] < best
        best, pick = np.where(better, sq[c], best), np.where(better, c, pick)
    return pick
