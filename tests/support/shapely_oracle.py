"""The outside oracle for bar geometry: a bar as a shapely segment."""

import numpy as np
import shapely


def bar_segment(pose, h) -> shapely.LineString:
    """The centreline of a bar at ``pose`` (x, y, theta) with half length ``h``."""
    u = np.array([np.cos(pose[2]), np.sin(pose[2])])
    return shapely.LineString([pose[:2] - h * u, pose[:2] + h * u])
