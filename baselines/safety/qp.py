"""Minimal-change QP over 3 variables, vectorised over many independent problems.

For every row r: minimise |x - x0|^2 subject to G x >= b (C linear constraints on x in R^3).
With 3 variables the solution lies on at most 3 linearly independent active constraints,
so ``min_change`` enumerates the active sets of size 0 to 3 (fixed index arrays, built
once per C), projects x0 onto each set's affine subspace in closed form (one row: along
its normal; two: a 2 x 2 Gram inverse; three: the point where the three planes meet, by
Cramer's rule), and keeps the candidate that is feasible with non-negative multipliers
(KKT): the exact optimum, the projection of x0 onto the affine hull of an independent
subset of its active constraints. Sizes are tried in turn, each for the rows still
unsolved, so most rows stop after one or two. No loop over rows or constraints (only
over the three sizes); the cost is at most O(rows * C^4) arithmetic, so C is kept small
(the caller picks the constraints nearest to binding).
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations

import numpy as np

#: A constraint set whose Gram determinant is below this fraction of the product of its rows'
#: squared norms is treated as dependent (its candidate is dropped; an independent subset covers it).
SINGULAR = 1e-12


@lru_cache(maxsize=32)
def active_sets(n_constraints: int) -> tuple[np.ndarray, ...]:
    """Index arrays (S_k, k) of every subset of size k = 1, 2, 3 of ``n_constraints`` constraints."""
    return tuple(
        np.array(list(combinations(range(n_constraints), k)), dtype=np.int64).reshape(-1, k) for k in (1, 2, 3)
    )


def _dot(a, b):
    return np.einsum("...c,...c->...", a, b)


def _one(x0, g, b, singles):
    """Projections onto each plane g_c . x = b_c: (points [R, S, 3], multipliers [R, S, 1], valid [R, S])."""
    g1 = g[:, singles[:, 0]]
    gg = _dot(g1, g1)
    valid = gg > 0
    lam = (b[:, singles[:, 0]] - _dot(g1, x0[:, None, :])) / np.where(valid, gg, 1.0)
    return x0[:, None, :] + lam[..., None] * g1, lam[..., None], valid


def _two(x0, g, b, pairs):
    """Projections onto each pair's line: x0 + G^T lambda, lambda = Gram^-1 (b - G x0)."""
    g1, g2 = g[:, pairs[:, 0]], g[:, pairs[:, 1]]
    r1 = b[:, pairs[:, 0]] - _dot(g1, x0[:, None, :])
    r2 = b[:, pairs[:, 1]] - _dot(g2, x0[:, None, :])
    a, c, d = _dot(g1, g1), _dot(g1, g2), _dot(g2, g2)
    det = a * d - c * c
    valid = det > SINGULAR * a * d
    det = np.where(valid, det, 1.0)
    l1, l2 = (d * r1 - c * r2) / det, (a * r2 - c * r1) / det
    return x0[:, None, :] + l1[..., None] * g1 + l2[..., None] * g2, np.stack((l1, l2), axis=-1), valid


def _three(x0, g, b, triples):
    """Intersections of each triple's planes (Cramer's rule with cross products), and their multipliers."""
    g1, g2, g3 = (g[:, triples[:, k]] for k in range(3))
    b1, b2, b3 = (b[:, triples[:, k]] for k in range(3))
    c23, c31, c12 = np.cross(g2, g3), np.cross(g3, g1), np.cross(g1, g2)
    det = _dot(g1, c23)
    scale = _dot(g1, g1) * _dot(g2, g2) * _dot(g3, g3)
    valid = det * det > SINGULAR * scale
    det = np.where(valid, det, 1.0)[..., None]
    x = (b1[..., None] * c23 + b2[..., None] * c31 + b3[..., None] * c12) / det
    step = x - x0[:, None, :]  # = G^T lambda, so lambda_k = (row k of G^-T) . step
    lam = np.stack((_dot(c23, step), _dot(c31, step), _dot(c12, step)), axis=-1) / det
    return x, lam, valid


_LEVELS = (_one, _two, _three)


def min_change(x0, g, b, tolerance: float = 1e-9):
    """``(x, feasible)``: per row the point of {G x >= b} nearest to x0, and whether one exists.

    ``x0`` [R, 3], ``g`` [R, C, 3], ``b`` [R, C]. Active sets are tried by size (0, then 1, 2, 3),
    each size only for the rows no smaller one solved; a candidate is the optimum when it is
    feasible and its multipliers are >= 0 (the KKT conditions, sufficient for this convex
    problem). Rows without one get x0 back and ``feasible`` False (the caller decides the fallback).
    """
    x0 = np.asarray(x0, dtype=float)
    g = np.asarray(g, dtype=float)
    b = np.asarray(b, dtype=float)
    rows, n_c = b.shape
    tol = tolerance * np.maximum(1.0, np.sqrt(_dot(g, g)))  # [R, C]
    x = x0.copy()
    feasible = np.all(np.einsum("rcj,rj->rc", g, x0) - b >= -tol, axis=1)
    todo = np.flatnonzero(~feasible)
    for level, subsets in zip(_LEVELS, active_sets(n_c)):
        if not len(todo) or not len(subsets):
            break
        gt, bt, xt = g[todo], b[todo], x0[todo]
        points, lam, ok = level(xt, gt, bt, subsets)
        slack = np.einsum("rcj,rmj->rmc", gt, points) - bt[:, None, :]
        ok &= np.all(slack >= -tol[todo][:, None, :], axis=-1) & np.all(lam >= -tolerance, axis=-1)
        cost = np.where(ok, np.sum((points - xt[:, None, :]) ** 2, axis=-1), np.inf)
        best = np.argmin(cost, axis=1)
        solved = np.isfinite(cost[np.arange(len(todo)), best])
        x[todo[solved]] = points[np.flatnonzero(solved), best[solved]]
        feasible[todo[solved]] = True
        todo = todo[~solved]
    return x, feasible
