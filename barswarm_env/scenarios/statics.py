"""Static bodies of a scenario (walls, trunks): capsules fixed in the world.

Every static body is a capsule: the points within ``radius`` of the segment from
``a`` to ``b`` (a disc when ``a == b``). The physics adds each as a pymunk static
shape (``pymunk.Segment``, or ``pymunk.Circle`` for a disc), the renderer draws it,
and pose validation keeps bars clear of it. Distances here are between centrelines
(a bar's axis and a static body's axis); a bar's body reaches ``config.contact_radius``
from its axis, a static body ``radius`` from its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import segment_closest, unit


@dataclass(frozen=True, eq=False)
class StaticBodies:
    """M static capsules: ends ``a``, ``b`` (M, 2) and ``radius`` (M,), all in metres."""

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray

    def __post_init__(self) -> None:
        a = np.array(self.a, dtype=float).reshape(-1, 2)
        b = np.array(self.b, dtype=float).reshape(-1, 2)
        radius = np.broadcast_to(np.array(self.radius, dtype=float), (len(a),)).copy()
        if a.shape != b.shape:
            raise ValueError(f"static bodies: ends a {a.shape} and b {b.shape} must have the same shape (M, 2)")
        for name, value in (("a", a), ("b", b), ("radius", radius)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"static bodies: {name} must be finite, got {value[~np.isfinite(value)][0]!r}")
        if len(radius) and radius.min() <= 0.0:
            raise ValueError(f"static bodies: radius must be > 0, got {float(radius.min())!r}")
        for name, value in (("a", a), ("b", b), ("radius", radius)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def discs(cls, centres, radius) -> StaticBodies:
        """Discs (trunks, posts) of ``radius`` at ``centres`` (M, 2)."""
        centres = np.array(centres, dtype=float).reshape(-1, 2)
        return cls(centres, centres, radius)

    def __len__(self) -> int:
        return len(self.radius)

    @property
    def midpoints(self) -> np.ndarray:
        return 0.5 * (self.a + self.b)

    @property
    def half_lengths(self) -> np.ndarray:
        return 0.5 * np.hypot(*(self.b - self.a).T)

    def axis_distances(self, poses: np.ndarray, half_lengths: np.ndarray) -> np.ndarray:
        """(N, M) distance from each bar's centreline (poses (N, 3), half lengths (N,)) to each static axis."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        n, m = len(poses), len(self)
        out = np.empty((n, m))
        if m == 0 or n == 0:
            return out
        p, u = poses[:, :2], unit(poses[:, 2])
        h = np.asarray(half_lengths, dtype=float).reshape(n)
        k = self.half_lengths
        seg = k > 0.0
        if seg.any():  # segment to segment
            v = (self.b[seg] - self.a[seg]) / (2.0 * k[seg, None])
            d = segment_closest(p[:, None], u[:, None], h[:, None], self.midpoints[None, seg], v[None], k[None, seg])[0]
            out[:, seg] = d
        if (~seg).any():  # point (disc centre) to segment: clip its projection onto the bar
            c = self.a[~seg][None] - p[:, None]  # (N, D, 2)
            along = np.clip(np.einsum("ndk,nk->nd", c, u), -h[:, None], h[:, None])
            w = c - along[..., None] * u[:, None]
            out[:, ~seg] = np.hypot(w[..., 0], w[..., 1])
        return out


#: A scenario without static bodies.
NO_STATIC_BODIES = StaticBodies(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


def check_clear_of_statics(poses: np.ndarray, statics: StaticBodies, config, what: str = "options['poses']") -> None:
    """Refuse start poses whose bar (or, with robots, carrying robots) touches a static body.

    A bar's body reaches ``contact_radius`` from its axis; the pose must keep it at least
    ``start_margin`` from the static body's surface, as between bars.
    """
    if not len(statics):
        return
    d = statics.axis_distances(poses, config.half_lengths)
    need = config.contact_radius + statics.radius[None, :] + config.start_margin
    bad = np.argwhere(d < need)
    if len(bad):
        k, s = bad[0]
        raise ValueError(
            f"{what}: bar {k} touches static body {s} (centreline distance {float(d[k, s])!r} < "
            f"contact_radius + static radius + start_margin = {float(need[0, s])!r}); start poses must "
            "keep every bar clear of the scenario's static bodies"
        )
