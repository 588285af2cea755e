"""The two-unicycle embodiment (paper section V-A): each bar carried by two differential-drive robots.

Robot A holds end A of its bar (p - h u), robot B end B (p + h u). A robot is a
disc whose body centre is its wheel axle; it holds the bar at its control point,
``control_offset`` (the paper's g = 0.051 m) ahead of the axle along its heading,
through a SlideJoint with ``coupling_backlash`` of play (rotation free), like
the paper's wooden coupling. Robots run under the bars: they collide with other
robots, bars with other bars, robots never with bars. A robot moves only along its heading: its kinematic
control body is given velocity q (cos phi, sin phi) and turn rate w, re-aimed
along the current heading at every physics step, and drags the robot through a
PivotJoint (bounded traction force: lateral slip resisted up to
``robot_max_force``) and a GearJoint (bounded torque). Robots start facing
theta + ``robot_start_heading`` (pi/2 by default: across their bar).

Body order for pymunk's batch API: bars (N), robots (2N: A_0, B_0, A_1, ...),
control bodies (2N).
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as batch

from ...config import BarSwarmConfig
from ...physics import World

#: Collision category of the robots' discs (robots touch robots and static bodies, never bars): a bit
#: the physics' own categories (``BAR_CATEGORY``, ``STATIC_CATEGORY``) do not use.
ROBOT_CATEGORY = 0b10

#: Robot A at end -1 (p - h u), robot B at end +1 (p + h u).
END_SIGNS = (-1.0, 1.0)


class UnicycleWorld(World):
    """N bars, each coupled to two unicycle robots at its ends (``embodiment="unicycle"``)."""

    def __init__(self, config: BarSwarmConfig):
        super().__init__(config)
        n, cfg = self.n, config
        self.bars: list[pymunk.Body] = [self.add_bar(k, float(h)) for k, h in enumerate(cfg.half_lengths)]
        self.robots: list[pymunk.Body] = []
        for k, h in enumerate(cfg.half_lengths):
            for sign in END_SIGNS:
                robot = pymunk.Body(cfg.robot_mass, pymunk.moment_for_circle(cfg.robot_mass, 0, cfg.robot_radius))
                shape = pymunk.Circle(robot, cfg.robot_radius)
                shape.friction = cfg.robot_friction
                shape.filter = pymunk.ShapeFilter(group=k + 1, categories=ROBOT_CATEGORY, mask=ROBOT_CATEGORY)
                self._register(robot, shape, k)
                coupling = pymunk.SlideJoint(
                    robot, self.bars[k], (cfg.control_offset, 0), (sign * float(h), 0), 0.0, cfg.coupling_backlash
                )
                self.space.add(coupling)
                self.robots.append(robot)
        self.controls = [self.add_actuator(r, cfg.robot_max_force, cfg.robot_max_torque) for r in self.robots]
        self._drive = np.zeros((2 * n, 2))
        self._write = np.zeros((5 * n, 3))
        self._write_buffer = batch.Buffer()
        self._write_buffer.set_float_buf(self._write)

    def set_poses(self, poses: np.ndarray) -> None:
        """Place every bar at ``poses`` (N, 3) with its robots' control points on its ends, all at rest."""
        cfg = self.config
        g = cfg.control_offset
        for k, (x, y, theta) in enumerate(poses):
            h = cfg.half_lengths[k]
            u = np.array([np.cos(theta), np.sin(theta)])
            bodies = [(self.bars[k], (x, y), theta)]
            for e, sign in enumerate(END_SIGNS):
                heading = theta + cfg.robot_start_heading
                end = np.array([x, y]) + sign * h * u
                axle = end - g * np.array([np.cos(heading), np.sin(heading)])
                bodies.append((self.robots[2 * k + e], tuple(axle), heading))
                bodies.append((self.controls[2 * k + e], tuple(axle), heading))
            for body, pos, angle in bodies:
                body.position = (float(pos[0]), float(pos[1]))
                body.angle = float(angle)
                body.velocity = (0.0, 0.0)
                body.angular_velocity = 0.0
                self.space.reindex_shapes_for_body(body)
        self._drive[:] = 0.0
        self.clear_contacts()

    @property
    def command_buffer(self) -> np.ndarray:
        """(2N, 2) drive commands (q m/s, w rad/s) of the robots, A_0, B_0, A_1, ... held by ``advance``."""
        return self._drive

    def robot_state(self) -> np.ndarray:
        """(2N, 6) robots' (x, y, heading, vx, vy, omega) of their axle, A_0, B_0, A_1, ..."""
        return self.read()[self.n : 3 * self.n].copy()

    def advance(self) -> None:
        """Hold the drive commands for one control period, re-aimed along each heading every physics step."""
        n, h = self.n, self.config.physics_dt
        q, w = self._drive[:, 0], self._drive[:, 1]
        self.step_events.clear()
        for _ in range(self.config.substeps):
            rows = self.read()
            self._write[: 3 * n] = rows[: 3 * n, 3:6]
            heading = rows[n : 3 * n, 2]
            self._write[3 * n :, 0] = q * np.cos(heading)
            self._write[3 * n :, 1] = q * np.sin(heading)
            self._write[3 * n :, 2] = w
            self.write(self._write_buffer)
            self.physics_step(h)
