"""Columns of the world state: one definition for the worlds, the backends and the compiled kernels.

``World.state()`` returns an (N, 6) float64 array of the bars' physical state, one row per
bar, in these columns (angle unwrapped). The kernels take ``KERNEL_COLUMNS`` as an argument,
so that their cached compiled code never freezes a stale copy of this order.
"""

from __future__ import annotations

import numpy as np

STATE_COLUMNS = ("x", "y", "angle", "vx", "vy", "omega")
X, Y, ANGLE, VX, VY, OMEGA = range(len(STATE_COLUMNS))
#: (x, y, angle, vx, vy, omega) column indices, as the kernels take them.
KERNEL_COLUMNS = np.array((X, Y, ANGLE, VX, VY, OMEGA), dtype=np.int64)
