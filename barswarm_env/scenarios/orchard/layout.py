"""Where the trees of an orchard stand: rows of trunks, the corridors between them, the headlands.

The rows run along the x axis. Row k (k = 0 .. n_rows - 1) lies at
y_k = (k - (n_rows - 1) / 2) row_spacing; its trees stand tree_spacing apart at
x_j = (j - (trees_per_row - 1) / 2) tree_spacing, each moved by a uniform jitter in
[-trunk_jitter, trunk_jitter] along both axes and left out with probability
gap_probability. A corridor is the free strip between two neighbouring rows. The
headlands are the free strips of length ``headland`` beyond both ends of the rows,
across the whole orchard's width: the swarm turns there, and ``orchard_transit``
crosses from the west headland (x < row start) to the east one.

``plant`` is seeded through the caller's ``numpy.random.Generator`` and rejects
layouts whose trunks could touch each other (jitter too large for the spacing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OrchardLayout:
    """Trunk discs and the orchard's free regions (all in metres, world frame)."""

    #: (M, 2) trunk centres, row by row; missing trees are left out.
    trunks: np.ndarray
    trunk_radius: float
    #: (n_rows,) y of each row's line, south to north.
    rows_y: np.ndarray
    #: x of the first and last tree position of every row (before jitter).
    row_start: float
    row_end: float
    headland: float

    @property
    def corridors_y(self) -> np.ndarray:
        """(n_rows - 1,) y of each corridor's centre line."""
        return 0.5 * (self.rows_y[1:] + self.rows_y[:-1])

    @property
    def half_width(self) -> float:
        """Half the orchard's extent across the rows (to the outer rows' lines)."""
        return float(self.rows_y[-1]) if len(self.rows_y) else 0.0

    def headland_box(self, side: int) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the west (``side=-1``) or east (``side=+1``) headland."""
        if side not in (-1, 1):
            raise ValueError(f"side={side!r} is invalid: must be -1 (west) or +1 (east)")
        edge = self.row_end if side == 1 else self.row_start
        lo, hi = sorted((edge + side * self.trunk_radius, edge + side * (self.trunk_radius + self.headland)))
        return lo, hi, -self.half_width, self.half_width


def _check(name: str, value, low: float, strict: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise TypeError(f"{name}={value!r} is invalid: must be a finite number")
    if value < low or (strict and value == low):
        raise ValueError(f"{name}={value!r} is invalid: must be {'>' if strict else '>='} {low}")


def plant(
    rng: np.random.Generator,
    n_rows: int,
    trees_per_row: int,
    row_spacing: float,
    tree_spacing: float,
    trunk_radius: float,
    trunk_jitter: float = 0.0,
    gap_probability: float = 0.0,
    headland: float = 0.0,
) -> OrchardLayout:
    """Seeded orchard layout (see the module docstring); raises ``ValueError`` naming a bad argument."""
    for name, value in (("n_rows", n_rows), ("trees_per_row", trees_per_row)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name}={value!r} is invalid: must be an int >= 1")
    _check("trunk_radius", trunk_radius, 0.0, strict=True)
    _check("row_spacing", row_spacing, 0.0, strict=True)
    _check("tree_spacing", tree_spacing, 0.0, strict=True)
    _check("trunk_jitter", trunk_jitter, 0.0, strict=False)
    _check("headland", headland, 0.0, strict=False)
    _check("gap_probability", gap_probability, 0.0, strict=False)
    if gap_probability >= 1.0:
        raise ValueError(f"gap_probability={gap_probability!r} is invalid: must be in [0, 1)")
    # jittered trunks of one row (or of neighbouring rows) must not touch
    reach = 2.0 * (trunk_radius + trunk_jitter)
    for name, spacing in (("tree_spacing", tree_spacing), ("row_spacing", row_spacing)):
        if spacing <= reach:
            raise ValueError(
                f"{name}={spacing!r} is invalid: must exceed 2 (trunk_radius + trunk_jitter) = {reach!r} "
                "so that no two trunks can touch"
            )
    rows_y = (np.arange(n_rows) - 0.5 * (n_rows - 1)) * row_spacing
    xs = (np.arange(trees_per_row) - 0.5 * (trees_per_row - 1)) * tree_spacing
    grid = np.stack(np.meshgrid(xs, rows_y), axis=-1).reshape(-1, 2)
    grid = grid + rng.uniform(-trunk_jitter, trunk_jitter, grid.shape)
    kept = rng.random(len(grid)) >= gap_probability
    return OrchardLayout(
        trunks=grid[kept],
        trunk_radius=float(trunk_radius),
        rows_y=rows_y,
        row_start=float(xs[0]),
        row_end=float(xs[-1]),
        headland=float(headland),
    )
