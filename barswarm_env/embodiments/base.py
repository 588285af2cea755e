"""The embodiment protocol: everything the env and the config need to know about a body.

The expert's adapter for a body is registered on the baselines side by the embodiment's name
(``baselines.adapter_registry``): the env layer names nothing above it.

An embodiment is a stateless object (one per registered name): per-episode data live
in its world (``make_world``) and in the per-step ``body_state`` that ``observe``
returns, which the env keeps and hands back to ``metrics``, ``render_extras``,
``carrier_spacing`` and the ``extras``. Defaults are those of a rigid bar driven by its
own actuator; a subclass overrides what its body changes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..observations import ObservationLayout, ObsField

if TYPE_CHECKING:
    from ..config import BarSwarmConfig
    from ..physics import World


class Embodiment(ABC):
    """One robot body: world construction, actions, observations, metrics, rendering."""

    #: Registry name (``BarSwarmConfig.embodiment``).
    name: str = ""
    #: Meaning of each action component, in order; the action space is Box(-1, 1, (len,)).
    action_fields: tuple[str, ...] = ()
    #: Blocks this body adds to each agent's own observation, after own_velocity and own_half_length.
    observation_fields: tuple[ObsField, ...] = ()
    # Per-scenario overrides for one body live with the scenario (``Scenario.embodiment_presets``).
    #: Resident bytes per bar of its pymunk world (``capacity``; measured by ``benchmarks.bench_memory``).
    world_bytes_per_bar: int = 8_000
    #: Env attributes this body adds: name -> ``f(body_state, config)`` (e.g. ``robot_poses``).
    extras: Mapping[str, Callable[[Any, BarSwarmConfig], Any]] = MappingProxyType({})
    #: Action columns driven by each wheeled carrier, one tuple per carrier (``wheel_slip`` scales
    #: each carrier's columns by one factor); empty: no wheels, ``wheel_slip`` is refused.
    slip_groups: tuple[tuple[int, ...], ...] = ()

    @property
    def action_size(self) -> int:
        return len(self.action_fields)

    def observation_layout(self, n_slots: int) -> ObservationLayout:
        return ObservationLayout(n_slots, self.observation_fields)

    def __repr__(self) -> str:
        return f"<embodiment {self.name!r}>"

    # ------------------------------------------------------------------ config
    def thinnest_radius(self, cfg: BarSwarmConfig) -> float:
        """Radius of the thinnest colliding body (sets the contact solver's slop)."""
        return cfg.bar_radius

    def contact_radius(self, cfg: BarSwarmConfig) -> float:
        """Distance from a bar's centreline within which its body (bar or carriers) may reach."""
        return cfg.bar_radius

    def actuator_pushes(self, cfg: BarSwarmConfig) -> dict[str, float]:
        """Per actuator bound field: how far its saturated force could push its body in one physics step,
        in units of ``thinnest_radius`` (see ``BarSwarmConfig.actuator_pushes``)."""
        h2 = cfg.physics_dt**2 / cfg.thinnest_radius
        tip = min(cfg.max_torque / cfg.shortest_half_length, cfg.max_force)
        return {"max_force": cfg.max_force * h2 / cfg.bar_mass, "max_torque": tip * h2 / cfg.bar_mass}

    def check_config(self, cfg: BarSwarmConfig) -> None:  # noqa: B027  (optional hook)
        """Raise ``ValueError`` for field combinations this body cannot run (beyond the common checks)."""

    # ------------------------------------------------------------------- world
    @abstractmethod
    def make_world(self, cfg: BarSwarmConfig) -> World:
        """A new world of ``cfg.n_bars`` bars (rows 0..N-1 of its state) with this body's actuators."""

    @abstractmethod
    def commands(self, act: np.ndarray, state: np.ndarray, world: World, backend) -> bool:
        """Fill ``world.command_buffer`` from validated (N, action_size) actions (clipping them to [-1, 1]);
        False if an action is not finite. ``backend`` is the env's snapshot backend."""

    def observe(self, world: World, state: np.ndarray, obs: np.ndarray, layout: ObservationLayout, cfg) -> Any:
        """Fill this body's observation fields of ``obs`` (N, size) in place; return the step's body state."""
        return None

    # ---------------------------------------------------------- metrics, render
    def metrics(self, body_state: Any, cfg: BarSwarmConfig) -> dict[str, float]:
        """Extra entries of ``swarm_metrics()``."""
        return {}

    def carrier_spacing(self, body_state: Any, cfg: BarSwarmConfig) -> np.ndarray | None:
        """(N,) distance between the two points that carry each bar, or None if nothing carries it."""
        return None

    def render_extras(self, body_state: Any, cfg: BarSwarmConfig) -> dict[str, Any]:
        """Keyword arguments for ``SwarmRenderer.render`` beyond the bars (e.g. robots and their radius)."""
        return {}
