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

from .numpy_calls import clip, count_nonzero

#: The slots of ``ends_distance``'s work array, each a (2, P) block (x then y), gathered from the bars' D = 2 h u
#: and A = p - h u (``bar_ends``) so that every operation reads and writes contiguous blocks of equal shape (a
#: reversed, strided or broadcast operand costs about three times as much at these sizes): D_i, D_j, then D_j,
#: D_i (overwritten by D_j - R as D_j + N, and D_i + R), then A_j, A_i and A_i, A_j (overwritten by
#: N = A_j - A_i and R = A_i - A_j).
_D_I, _D_J, _DJ_MINUS_R, _R_PLUS_DI, _N, _R = 0, 1, 2, 3, 6, 7
_SLOTS = 8
#: The rows of the dot products (a . b of two slots) and the four cross products (a x b) of the crossing
#: test, all from one product of one gather (the left factors, then the right ones) of the work array: l_ii,
#: l_jj and the factors r_i and -r_j of the squared distances' linear terms (side by side: the four factors of
#: the candidates' terms, one product), then the four numerators of the candidates' parameters (-r_i,
#: l_ij - r_i, r_j, r_j + l_ij: the second and fourth are filled in from the first and third), l_ij, r_r.
_L_II, _LINEAR, _NUM, _L_IJ, _R_R, _CROSS = 0, slice(2, 4), slice(4, 8), 8, 9, slice(10, 14)
_DOT_LEFT = (_D_I, _D_J, _R, _N, _N, _D_I, _R, _D_I, _D_I, _R)
_DOT_RIGHT = (_D_I, _D_J, _D_I, _D_J, _D_I, _D_I, _D_J, _D_I, _D_J, _R)
#: The crosses: D_i x R (-o_1), R x D_j (-o_3), D_i x (D_j - R) (o_2), D_j x (R + D_i) (o_4).
_LEFT = np.array(_DOT_LEFT + (_D_I, _R, _D_I, _D_J))
_RIGHT = np.array(_DOT_RIGHT + (_R, _D_J, _DJ_MINUS_R, _R_PLUS_DI))
#: The right factors' component: x, y for the dots and y, x for the crosses (so that the product's two rows
#: are a_x b_x, a_y b_y and a_x b_y, a_y b_x).
_RIGHT_COMPONENT = np.array(((0,) * len(_DOT_LEFT) + (1,) * 4, (1,) * len(_DOT_LEFT) + (0,) * 4))
_ROWS = len(_LEFT)
#: (kind, which bar) of the work slots in ``bar_ends``'s table: D_i, D_j, D_j, D_i, A_j, A_i, A_i, A_j.
_SLOT_KIND = np.array((0, 0, 0, 0, 1, 1, 1, 1))
_SLOT_BAR = np.array((0, 1, 1, 0, 1, 0, 0, 1))
#: The fixed halves of the candidates: t = 0, 1 (candidates 0 and 1) and u = 0, 1 (candidates 2 and 3).
_ENDS = np.array(((0.0,), (1.0,)))
_ZERO, _ONE = np.zeros(()), np.ones(())  # clip's bounds as arrays: the same values, a cheaper call


def bar_ends(p, u, h, scales=None, out=None) -> np.ndarray:
    """(3, 2, M): of each bar, D = 2 h u, A = p - h u (end A) and a spare row, each x then y (into ``out``).

    ``p`` and ``u`` are (2, M) (components first), ``h`` (M,) or a scalar (``scales``: ``end_scales(h)``, if the
    caller keeps it); ``ends_distance`` reads pairs of these columns (the same floats as ``segment_closest``'s).
    """
    table = np.empty((3,) + p.shape) if out is None else out
    if scales is None:
        np.multiply(2.0 * h, u, out=table[0])
        np.multiply(h, u, out=table[1])
    else:
        np.multiply(scales, u, out=table[0:2])  # 2 h u and h u in one call
    np.subtract(p, table[1], out=table[1])
    return table


def end_scales(h: np.ndarray) -> np.ndarray:
    """(2, 1, M): 2 h and h, the factors of ``bar_ends``' D = 2 h u and h u."""
    return np.array((2.0 * h, h))[:, None, :]


class Workspace:
    """The buffers of ``ends_distance`` for batches of P pairs, and every operand's view of them, made once.

    At 45 pairs making a view costs about a tenth of the numpy call that reads it; a workspace serves one
    call at a time (a caller keeps one per batch size: the numpy backend one per env).
    """

    def __init__(self, p: int):
        self.n_pairs = p
        self.pairs, self.factor_ends = _factor_indices(p) if p <= FACTOR_CACHE_PAIRS else _factors(p)
        work = self.work = np.empty((_SLOTS, 2, p))
        self.work_flat = work.reshape(-1)
        self.a_ji, self.a_ij = work[4:6], work[6:8]  # (A_j, A_i), (A_i, A_j), then (N, R)
        self.d_ji, self.crossed = work[2:4], work[2:4]  # (D_j, D_i), then (D_j - R as D_j + N, D_i + R)
        self.d_ij, self.r = work[_D_I : _D_J + 1], work[_R]
        factors = self.factors_lr = np.empty((2, 2, _ROWS, p))  # the left factors, then the right ones
        self.factors_flat, self.left_f, self.right_f = factors.reshape(-1), factors[0], factors[1]
        prod = self.prod = self.left_f  # the products written over their left factors
        dots = self.dots = prod[0, : _CROSS.start]
        self.dots_y = prod[1, : _CROSS.start]
        num = dots[_NUM]
        self.num_known, self.num_sums, self.l_ij = num[0::2], num[1::2], dots[_L_IJ]
        self.num = num.reshape(2, 2, p)
        self.l_ii_jj = dots[_L_II : _L_II + 2, None]
        self.factors, self.r_r = dots[_L_II : _LINEAR.stop, None], dots[_R_R]  # l_ii, l_jj, r_i, -r_j
        cand = self.cand = np.empty((2, 4, p))  # (t, u) of the four candidates, the fixed halves written once
        halves = cand.reshape(4, 2, p)
        halves[0::3] = _ENDS
        self.free, self.u_of, self.cand_flat = halves[1:3], cand[1], cand.reshape(2, -1)
        # t t, u u, 2 t, 2 u of each candidate, then (times the factors) t t l_ii, u u l_jj, 2 t r_i, 2 u (-r_j)
        terms = self.terms = np.empty((4, 4, p))
        self.square, self.twice, self.twice_t = terms[0:2], terms[2:4], terms[2]
        self.later_terms = tuple(terms[1:])
        self.mixed = np.empty((4, p))  # 2 t u l_ij
        self.sq = np.empty((4, p))
        self.pick, self.pairs_n = np.empty(p, dtype=np.intp), np.array(p)  # P as an array: the cheaper operand
        self.test = np.empty((4, p), dtype=bool)
        self.finite = False  # after a call: every squared distance was finite, so is every distance returned
        self.tu = np.empty((2, p))
        self.tu_b = self.tu[:, None]
        step = self.step = np.empty((2, 2, p))
        self.step_i, self.step_j = step[0], step[1]
        w = self.w = np.empty((2, p))
        self.w_x, self.w_y = w[0], w[1]
        cross = self.cross = prod[0, _CROSS]
        self.cross_y = prod[1, _CROSS]
        self.both_1, self.both_2, self.both = cross[0:2], cross[2:4], cross[0:2]
        self.both_x, self.both_y = self.both[0], self.both[1]


class PairPlan:
    """The flat indices ``ends_distance`` gathers with, for the pairs (i[k], j[k]) of N bars, and a workspace.

    Built once per edge list (the numpy backend keeps the complete graph's): the pairs' columns of
    ``bar_ends``'s table as the (6, 2, P) work array; ``space`` a ``Workspace`` of P pairs, if None one kept
    here for up to ``FACTOR_CACHE_PAIRS`` pairs (larger batches are computed in chunks of ``CHUNK_PAIRS``
    through one workspace per call: a workspace takes about 1.4 kB per pair).
    """

    def __init__(self, i, j, n: int, space: Workspace | None = None):
        p = self.n_pairs = len(i)
        bars = np.array((i, j))[_SLOT_BAR]  # (6, P)
        ends = ((2 * _SLOT_KIND)[:, None, None] + np.arange(2)[None, :, None]) * n + bars[:, None, :]
        self.ends = ends.reshape(-1)
        if space is not None and space.n_pairs != p:
            raise ValueError(f"space has {space.n_pairs} pairs, the plan {p}: a workspace serves one batch size")
        self.space = space if space is not None else Workspace(p) if p <= FACTOR_CACHE_PAIRS else None


#: Up to this many pairs ``PairPlan`` keeps the factors' indices of a batch size (the proximity graph's
#: edge count changes every step, within a few sizes at small N; at most 64 sizes, about 15 MB); larger
#: batches build theirs.
FACTOR_CACHE_PAIRS = 512


def _factors(p: int) -> tuple[np.ndarray, np.ndarray]:
    """(arange(P), the left factors' then the right factors' flat indices into a (_SLOTS, 2, P) work array)."""
    pairs = np.arange(p)
    left = ((2 * _LEFT + np.arange(2)[:, None])[..., None] * p + pairs).reshape(-1)
    right = ((2 * _RIGHT + _RIGHT_COMPONENT)[..., None] * p + pairs).reshape(-1)
    return pairs, np.concatenate((left, right))


_factor_indices = functools.lru_cache(maxsize=64)(_factors)


def ends_distance(table: np.ndarray, plan: PairPlan) -> np.ndarray:
    """``segment_closest``'s distance of ``plan``'s pairs (bit for bit) from ``bar_ends``'s table of the bars.

    34 numpy calls per batch, on the views of the plan's workspace (``space.finite`` then tells whether every
    distance is finite): the gather, R and N and the crossing test's two sums in two calls, the dot and cross
    products in one product of one gather, the candidates' parameters in one addition, one division and one
    clip, their squared distances on (4, P) rows, the first least by ``argmin``.
    """
    if plan.space is not None:
        return _distances(table, plan.ends, plan.space)
    n = plan.n_pairs  # a large batch: in chunks of CHUNK_PAIRS pairs through one workspace (memory bounded)
    out, ends, space = np.empty(n), plan.ends.reshape(_SLOTS, 2, n), None
    for first in range(0, n, CHUNK_PAIRS):
        last = min(first + CHUNK_PAIRS, n)
        if space is None or space.n_pairs != last - first:
            space = Workspace(last - first)
        out[first:last] = _distances(table, np.ascontiguousarray(ends[:, :, first:last]).reshape(-1), space)
    return out


#: The pairs ``ends_distance`` computes at a time for a plan without a workspace (about 6 MB of buffers).
CHUNK_PAIRS = 4096


def _distances(table: np.ndarray, ends: np.ndarray, s: Workspace) -> np.ndarray:
    """``ends_distance`` of the pairs whose work array ``ends`` (flat indices into ``table``) gathers."""
    # every take into a buffer with mode="clip": the indices are the plan's, always in range, and with the
    # default mode numpy takes into a temporary first (about twice the time at these sizes)
    table.reshape(-1).take(ends, out=s.work_flat, mode="clip")  # D_i, D_j, D_j, D_i, A_j, A_i, A_i, A_j
    np.subtract(s.a_ji, s.a_ij, out=s.a_ij)  # N = A_j - A_i, R = A_i - A_j
    np.add(s.d_ji, s.a_ij, out=s.crossed)  # D_j + N, D_i + R
    s.work_flat.take(s.factor_ends, out=s.factors_flat, mode="clip")  # the products' left and right factors
    np.multiply(s.left_f, s.right_f, out=s.prod)  # (2, 14, P)
    np.add(s.dots, s.dots_y, out=s.dots)  # the x terms plus the y terms
    np.add(s.num_known, s.l_ij, out=s.num_sums)  # l_ij - r_i as -r_i + l_ij, r_j + l_ij
    # the candidates (t, u) of segment_closest, one per column: (0, u_0), (1, u_1), (t_2, 0), (t_3, 1)
    free, cand, sq = s.free, s.cand, s.sq
    np.divide(s.num, s.l_ii_jj, out=free)  # t of candidates 2, 3; u of 0, 1
    clip(free, _ZERO, _ONE, out=free)
    # _sq's terms: r_r + t t l_ii + u u l_jj + 2 t r_i - 2 u r_j - 2 t u l_ij, left to right
    np.multiply(cand, cand, out=s.square)
    np.add(cand, cand, out=s.twice)  # 2 t, 2 u (exactly 2 * t, 2 * u)
    np.multiply(s.twice_t, s.u_of, out=s.mixed)  # 2 t u
    np.multiply(s.mixed, s.l_ij, out=s.mixed)
    np.multiply(s.terms, s.factors, out=s.terms)  # t t l_ii, u u l_jj, 2 t r_i, 2 u (-r_j) in one product
    np.add(s.r_r, s.square[0], out=sq)
    for term in s.later_terms:
        np.add(sq, term, out=sq)
    np.subtract(sq, s.mixed, out=sq)
    pick = sq.argmin(axis=0, out=s.pick)  # the first least (as segment_closest's strict comparisons pick)
    # finite squared distances (so finite R, D_i, D_j and t, u: every distance is finite); else, if one is NaN,
    # segment_closest's rule: argmin takes a NaN for the least, segment_closest not
    s.finite = count_nonzero(np.isfinite(sq, out=s.test)) == sq.size
    if not s.finite and count_nonzero(np.isnan(sq, out=s.test)):
        pick = _first_least_with_nan(sq)
    np.multiply(pick, s.pairs_n, out=pick)
    np.add(pick, s.pairs, out=pick)
    s.cand_flat.take(pick, axis=1, out=s.tu, mode="clip")
    np.multiply(s.tu_b, s.d_ij, out=s.step)  # t D_i, u D_j
    np.add(s.r, s.step_i, out=s.w)  # R + t D_i
    np.subtract(s.w, s.step_j, out=s.w)
    d = np.hypot(s.w_x, s.w_y)
    # crossing bars: d = 0 (segment_closest's o_1 o_2 < 0 and o_3 o_4 < 0, with o_1 and o_3 negated)
    np.subtract(s.cross, s.cross_y, out=s.cross)
    np.multiply(s.both_1, s.both_2, out=s.both)
    d[np.minimum(s.both_x, s.both_y, out=s.both_x) > 0] = 0.0
    return d


def _first_least_with_nan(sq: np.ndarray) -> np.ndarray:
    """Per column, the candidate segment_closest picks: candidate 0 unless a later one compares less."""
    pick, best = np.zeros(sq.shape[1], dtype=np.intp), sq[0]
    for c in range(1, len(sq)):
        better = sq[c] < best
        best, pick = np.where(better, sq[c], best), np.where(better, c, pick)
    return pick
