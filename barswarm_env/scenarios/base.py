"""The scenario protocol: one small class per scenario, resolved from the config by name.

A scenario decides what surrounds the swarm and what the task is; the embodiment decides
what the agents are. ``Scenario`` is the base class and the plain aggregation task (the
paper's reward and metrics); a new scenario overrides only what it changes:

=========================  ======================================================
class attribute/hook       meaning (default)
=========================  ======================================================
``preset``                 config overrides applied before the caller's keywords ({})
``params``                 the scenario's own parameter dataclass (None: no parameters); its
                           fields are keywords of ``make_config`` / ``parallel_env`` and read
                           as attributes of the config (``BarSwarmConfig.scenario_params``)
``check_config``           classmethod: refuse configs the scenario cannot run (nothing);
                           called by the config's validation, so a bad one never builds
``uses_spawn_size``        whether the spawn reads ``spawn_size`` (True); the sizing rules
                           scale it only then
``embodiment_presets``     {embodiment: overrides} on top of ``preset`` ({})
``observation_fields``     {name: width} of an extra observation block appended
                           after the embodiment's layout ({}: no block, layout unchanged)
``observation_bounds``     (low, high) of that block (unbounded)
``static_bodies(rng)``     the episode's ``StaticBodies`` (none); called at reset,
                           before the spawn, with the episode's generator
``sample_poses``           the spawn (``spawn.sample_poses``, then checked clear of
                           the static bodies)
``validate_poses``         user poses (``spawn.validate_poses`` plus static clearance)
``begin_episode``          called once a reset is accepted (stores the static bodies)
``update(swarm)``          after every reset and step, before the two below: the
                           scenario's own per-step quantities (nothing)
``observation_block``      (swarm) -> the extra block (N, size), or None without
                           ``observation_fields``
``add_position_noise``     (obs, own half lengths, sigma, rng): sensing noise on the extra
                           block's measured positions, in place (nothing)
``reward(swarm)``          (N,) rewards of the step: the drop of each bar's share of J
                           times ``reward_scale``, minus ``collision_penalty`` per new
                           contact with an agent and per new contact with a static body
``metrics(swarm)``         the ``swarm_metrics()`` entries of the task
                           (``metrics.aggregation_metrics``)
``render_extras``          draw on the frame before the bars (the static bodies)
``view``                   (centre or None, side in m) of the rendered view (None,
                           ``spawn_size``: follow the swarm's centroid)
``summary_metrics``        names of ``metrics`` entries whose final value an evaluation
                           puts in its episode summary (())
=========================  ======================================================

``swarm`` is the env's ``SwarmView`` of the current step (read-only arrays, contacts and
episode counters). The env applies ``reward="global"`` (the mean of these rewards) and the
failed bars' zeros after ``reward``. A scenario that adds reward terms overrides ``reward``
and adds them to ``super().reward(swarm)``; one that adds metrics extends
``super().metrics(swarm)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .. import metrics
from . import spawn
from .statics import NO_STATIC_BODIES, StaticBodies, check_clear_of_statics

if TYPE_CHECKING:
    from ..config import BarSwarmConfig
    from ..swarm_view import SwarmView


class Scenario:
    """Base scenario: the plain aggregation task (no static bodies, no extra observations; the paper's reward)."""

    preset: ClassVar[dict[str, Any]] = {}
    #: The scenario's own parameters: a frozen dataclass whose fields check themselves (None: none).
    params: ClassVar[type | None] = None
    embodiment_presets: ClassVar[dict[str, dict[str, Any]]] = {}
    observation_fields: ClassVar[dict[str, int]] = {}
    #: Metric names whose final value an evaluation adds to its episode summary.
    summary_metrics: ClassVar[tuple[str, ...]] = ()
    #: Whether the spawn draws midpoints in the ``spawn_size`` square (the sizing rules scale it only then).
    uses_spawn_size: ClassVar[bool] = True

    def __init__(self, config: BarSwarmConfig):
        self.config = config
        self.statics: StaticBodies = NO_STATIC_BODIES

    # ------------------------------------------------------------- presets
    @classmethod
    def presets_for(cls, embodiment: str) -> dict[str, Any]:
        """The config overrides of this scenario for ``embodiment``."""
        return {**cls.preset, **cls.embodiment_presets.get(embodiment, {})}

    @classmethod
    def check_config(cls, config: BarSwarmConfig) -> None:
        """Raise ``ValueError`` naming a field for a config this scenario cannot run (none by default)."""

    # --------------------------------------------------------- observations
    @property
    def observation_size(self) -> int:
        return int(sum(self.observation_fields.values()))

    def observation_slices(self, offset: int) -> dict[str, slice]:
        """Named slices of the extra block in the full observation, which starts at ``offset``."""
        slices, start = {}, int(offset)
        for name, width in self.observation_fields.items():
            slices[name] = slice(start, start + int(width))
            start += int(width)
        return slices

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the extra block, each (observation_size,) (default unbounded)."""
        size = self.observation_size
        return np.full(size, -np.inf, dtype=np.float32), np.full(size, np.inf, dtype=np.float32)

    # ------------------------------------------------------------- episode
    def static_bodies(self, rng: np.random.Generator) -> StaticBodies:
        """The episode's static bodies (drawn with ``rng`` if they are random); none by default."""
        return NO_STATIC_BODIES

    def sample_poses(self, rng: np.random.Generator, first_clear, statics: StaticBodies) -> np.ndarray:
        """Spawn poses (N, 3) clear of each other and of ``statics``."""
        poses = spawn.sample_poses(self.config, rng, first_clear)
        check_clear_of_statics(poses, statics, self.config, what=f"scenario {self.config.scenario!r}: spawned poses")
        return poses

    def validate_poses(self, poses, statics: StaticBodies) -> np.ndarray:
        """User poses for ``reset(options={"poses": ...})``, as a float copy (N, 3)."""
        arr = spawn.validate_poses(poses, self.config)
        check_clear_of_statics(arr, statics, self.config)
        return arr

    def begin_episode(self, statics: StaticBodies, poses: np.ndarray) -> None:
        """A reset was accepted: remember its static bodies (and, in subclasses, any per-episode state)."""
        self.statics = statics

    # -------------------------------------------------------------- per step
    def update(self, swarm: SwarmView) -> None:
        """The scenario's own quantities of the step, after every reset and step (nothing by default)."""

    def observation_block(self, swarm: SwarmView) -> np.ndarray | None:
        """The extra block (N, observation_size) of the step, or None when there is none (the default)."""
        if self.observation_fields:
            raise NotImplementedError(
                f"{type(self).__name__} declares observation_fields but does not define observation_block"
            )
        return None

    def add_position_noise(self, obs: np.ndarray, own_half_length: np.ndarray, sigma: float, rng) -> None:
        """Sensing noise on the scenario's own observation block, in place (nothing by default).

        ``sensing.SensingModel`` calls it on each measured observation (N, size) when
        ``sensing_position_noise`` = ``sigma`` > 0, after the neighbours' noise, with the bars'
        half lengths (N, 1) and the env's generator; a block of measured positions adds
        ``sigma`` noise to them and keeps its derived fields (distances) consistent.
        """

    def reward(self, swarm: SwarmView) -> np.ndarray:
        """(N,) the step's rewards: the drop of each bar's share of J, minus the contact penalty.

        The drop is times ``reward_scale``; ``collision_penalty`` is taken per new contact
        with another agent and, counted apart, per new contact with a static body.
        """
        cfg = self.config
        reward = swarm.share_drop()
        if cfg.reward_scale != 1.0:
            reward *= cfg.reward_scale
        if swarm.contact_events:
            reward -= cfg.collision_penalty * swarm.new_contacts
        if swarm.static_events:
            reward = reward - cfg.collision_penalty * swarm.new_static_contacts
        return reward

    def metrics(self, swarm: SwarmView) -> dict[str, float]:
        """The task's entries of ``swarm_metrics()``: the aggregation metrics (``metrics.aggregation_metrics``)."""
        return metrics.aggregation_metrics(swarm)

    # --------------------------------------------------------------- render
    @property
    def has_render_extras(self) -> bool:
        return bool(len(self.statics)) or type(self).render_extras is not Scenario.render_extras

    def view(self) -> tuple[np.ndarray | None, float]:
        """(world centre of the view, or None to follow the swarm's centroid; side of the view in m)."""
        return None, self.config.spawn_size

    def render_extras(self, pg, canvas, to_px) -> None:
        """Draw scenario items on the frame before the bars: the static bodies by default."""
        from ..render import draw_static_bodies

        draw_static_bodies(pg, canvas, to_px, self.statics)
