"""The ``unicycle`` embodiment (paper section V-A): each bar carried by two differential-drive robots.

Action ``(q_A, w_A, q_B, w_B)`` in [-1, 1]^4: linear and angular speed of the robot at
end A, then of the robot at end B, scaled by ``robot_max_speed`` and
``robot_max_turn_rate`` (the world: ``world.UnicycleWorld``). Each agent also
observes its robots (``robot_heading``, ``robot_offset``; ``robots.robot_observation``).
Extras: ``robot_positions`` (N, 2, 2) control points and ``robot_poses`` (N, 2, 3) axle
poses; metric ``pair_spacing_error``; the renderer draws the robots at ``robot_radius``.
"""

from __future__ import annotations

import numpy as np

from ...config import BarSwarmConfig
from ...observations import INF, ObsField
from ..base import Embodiment
from .robots import control_points, robot_observation, spacing_error
from .world import UnicycleWorld


def drive_commands(act: np.ndarray, config: BarSwarmConfig, drive: np.ndarray) -> bool:
    """Clipped (N, 4) actions into the robots' (2N, 2) (q m/s, w rad/s); False if not finite."""
    if not np.isfinite(act).all():
        return False
    scale = np.array((config.robot_max_speed, config.robot_max_turn_rate))
    drive[:] = np.clip(act, -1.0, 1.0).reshape(-1, 2) * scale
    return True


def robot_poses(robots: np.ndarray, cfg: BarSwarmConfig) -> np.ndarray:
    """(N, 2, 3) axle (x, y, heading) of robots A and B of every bar."""
    return robots[:, :3].reshape(-1, 2, 3).copy()


def robot_positions(robots: np.ndarray, cfg: BarSwarmConfig) -> np.ndarray:
    """(N, 2, 2) control points (where they hold the bar) of robots A and B of every bar."""
    return control_points(robots, cfg.control_offset)


class Unicycle(Embodiment):
    name = "unicycle"
    action_fields = ("q_A", "w_A", "q_B", "w_B")
    observation_fields = (
        ObsField("robot_heading", 4, -1.0, 1.0, "(sin, cos)(phi_A - angle), then robot B's"),
        ObsField("robot_offset", 4, -INF, INF, "control point - bar end, A then B, bar frame (m)"),
    )
    #: Ten aggregated bars rest 0.07-0.08 m apart at b = 0.02, closer than the robots under their
    #: ends can pass (hundreds of robot-robot contacts per episode, measured); b = 0.1 keeps them clear.
    world_bytes_per_bar = 24_000
    extras = {"robot_positions": robot_positions, "robot_poses": robot_poses}
    slip_groups = ((0, 1), (2, 3))  # robot A drives (q_A, w_A), robot B (q_B, w_B)

    # ------------------------------------------------------------------ config
    def thinnest_radius(self, cfg):
        return min(cfg.bar_radius, cfg.robot_radius)

    def contact_radius(self, cfg):
        # a robot disc lies within control_offset + robot_radius of its control point,
        # which stays within coupling_backlash of its bar end
        return max(cfg.bar_radius, cfg.control_offset + cfg.robot_radius + cfg.coupling_backlash)

    def actuator_pushes(self, cfg):
        # the robots' actuators drive the bars; each moves its robot and half of its bar
        h2 = cfg.physics_dt**2 / cfg.thinnest_radius
        carried = cfg.robot_mass + 0.5 * cfg.bar_mass
        lever = min(cfg.robot_max_torque / cfg.control_offset, cfg.robot_max_force)
        return {"robot_max_force": cfg.robot_max_force * h2 / carried, "robot_max_torque": lever * h2 / carried}

    def check_config(self, cfg):
        robot_travel = (cfg.robot_max_speed + cfg.robot_max_turn_rate * cfg.control_offset) * cfg.physics_dt
        if robot_travel > cfg.max_step_travel * cfg.robot_radius:
            raise ValueError(
                f"robot_max_speed={cfg.robot_max_speed!r}, robot_max_turn_rate={cfg.robot_max_turn_rate!r}, "
                f"dt={cfg.dt!r}, substeps={cfg.substeps!r} are invalid together: a robot may travel "
                f"{robot_travel:.4g} m per physics step, more than max_step_travel * robot_radius = "
                f"{cfg.max_step_travel!r} * {cfg.robot_radius!r}; need (robot_max_speed + robot_max_turn_rate "
                "* control_offset) * dt / substeps <= max_step_travel * robot_radius (raise substeps)"
            )

    # ------------------------------------------------------------------- world
    def make_world(self, cfg):
        return UnicycleWorld(cfg)

    def commands(self, act, state, world, backend) -> bool:
        return drive_commands(act, world.config, world.command_buffer)

    def observe(self, world, state, obs, layout, cfg):
        robots = world.robot_state()
        heading, offset = robot_observation(state, robots, world.half_lengths, cfg.control_offset)
        obs[:, layout.robot_heading] = heading
        obs[:, layout.robot_offset] = offset
        return robots

    # ---------------------------------------------------------- metrics, render
    def metrics(self, robots, cfg):
        return {"pair_spacing_error": float(np.abs(spacing_error(robots, cfg.half_lengths, cfg.control_offset)).max())}

    def carrier_spacing(self, robots, cfg):
        c = control_points(robots, cfg.control_offset)
        return np.linalg.norm(c[:, 1] - c[:, 0], axis=-1)

    def render_extras(self, robots, cfg):
        return {"robots": robot_poses(robots, cfg), "robot_radius": cfg.robot_radius}


EMBODIMENT = Unicycle()
