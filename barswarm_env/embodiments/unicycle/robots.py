"""Derived quantities of the two-unicycle embodiment: control points, robot observations, spacing error.

A robot's control point (where it holds its bar) lies ``control_offset`` ahead
of its axle along its heading. Robots come in (A, B) pairs per bar, A_0, B_0,
A_1, ... as ``UnicycleWorld.robot_state`` returns them.
"""

from __future__ import annotations

import numpy as np

from ...observations import rotate_into

END_SIGNS = np.array([-1.0, 1.0])


def control_points(robot_state: np.ndarray, offset: float) -> np.ndarray:
    """(N, 2, 2) control points of robots A and B of every bar from their (2N, 6) axle state."""
    heading = robot_state[:, 2]
    c = robot_state[:, :2] + offset * np.column_stack((np.cos(heading), np.sin(heading)))
    return c.reshape(-1, 2, 2)


def bar_ends(bar_state: np.ndarray, half_lengths: np.ndarray) -> np.ndarray:
    """(N, 2, 2) ends A (p - h u) and B (p + h u) of every bar, u along its physical angle."""
    u = np.column_stack((np.cos(bar_state[:, 2]), np.sin(bar_state[:, 2])))
    return bar_state[:, None, :2] + END_SIGNS[None, :, None] * half_lengths[:, None, None] * u[:, None, :]


def robot_observation(bar_state, robot_state, half_lengths, offset) -> tuple[np.ndarray, np.ndarray]:
    """Per bar, in its own frame: robot headings (N, 4) = (sin, cos) of A then B relative to the bar,
    and tracking offsets (N, 4) = control point minus bar end of A then B."""
    n = len(bar_state)
    rel = robot_state[:, 2].reshape(n, 2) - bar_state[:, 2:3]
    heading = np.stack((np.sin(rel), np.cos(rel)), axis=-1).reshape(n, 4)
    cos, sin = np.cos(bar_state[:, 2]), np.sin(bar_state[:, 2])
    delta = control_points(robot_state, offset) - bar_ends(bar_state, half_lengths)
    return heading, rotate_into(delta, cos[:, None], sin[:, None]).reshape(n, 4)


def spacing_error(robot_state: np.ndarray, half_lengths: np.ndarray, offset: float) -> np.ndarray:
    """(N,) relative deviation of each bar's robot-to-robot (control point) distance from 2h."""
    c = control_points(robot_state, offset)
    spacing = np.linalg.norm(c[:, 1] - c[:, 0], axis=-1)
    return (spacing - 2.0 * half_lengths) / (2.0 * half_lengths)
