"""Scenarios ``orchard``, ``orchard_aggregate`` and ``orchard_transit``: bars among rows of tree trunks.

The trunks are discs of ``trunk_radius`` planted by ``barswarm_env.scenarios.orchard.layout.plant``
(``orchard_rows`` rows along x, ``row_spacing`` apart, ``trees_per_row`` trees
``tree_spacing`` apart, jittered by ``trunk_jitter``, missing with ``gap_probability``, a
``headland`` of free space beyond both ends), drawn anew from the episode's generator at
every reset and added to the physics as static pymunk circles: bars (and, with
``embodiment="unicycle"``, their robots) collide with them, and the env counts those
contacts apart from the bar-bar ones (``new_static_contacts``, ``static_collisions``).

- ``orchard`` / ``orchard_aggregate``: bars spawn scattered in the corridors between the
  rows and should aggregate without touching each other or a trunk.
- ``orchard_transit``: bars spawn in the west headland and should reach the goal disc
  (``goal_radius``) at the centre of the east headland, aggregated: the episode's
  ``success`` is every bar wholly inside the disc with the swarm's diameter at most
  ``aggregation_diameter`` at some step.

Observation block (after the embodiment's layout, ``env.unwrapped.scenario_slices``):
``trunks``, ``observed_trunks`` slots of ``TRUNK.size`` (nearest first by the exact
segment-to-disc distance, within ``trunk_sensing_radius``; empty slots all zeros), and for
transit ``goal``, the goal centre minus the midpoint in the agent's frame (2), and
``row_direction``, the rows' direction (+x of the world) in the agent's frame (2, a unit vector).

Reward (``Orchard.reward``): the base scenario's (the drop of the agent's share of J, minus
``collision_penalty`` per new bar-bar and, apart, bar-trunk contact) plus the decrease since
the last step of the agent's trunk barrier (its observed trunks) and goal attraction
(``barswarm_env.scenarios.orchard.potential``), times ``reward_scale``. Metrics: the base scenario's,
then ``trunk_clearance`` and ``min_trunk_clearance`` (and for transit ``goal_reached``,
``success``, ``time_to_goal``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ...columns import KERNEL_COLUMNS
from ...geometry import HALF_PI
from ...physics import ANGLE
from ...snapshot import backend_name, pair_distance_extremes
from ..base import Scenario
from ..spawn import place_one_by_one
from ..statics import StaticBodies, check_clear_of_statics
from .disc_distance import segment_disc_distance
from .layout import OrchardLayout, plant
from .params import OrchardParams
from .potential import goal_potential, trunk_barrier
from .trunk_kernel import trunk_params, trunk_slots, trunk_slots_of_state
from .trunk_sensing import TrunkIndex, nearest_trunks

#: Candidate poses drawn at once by the orchard's spawn.
_BATCH = 64
#: Most trunks (orchard_rows * trees_per_row) an orchard may plant: every reset inserts each trunk
#: into the physics as a static shape, so far more make every reset slow.
MAX_TRUNKS = 10_000
#: Free space (m) around the orchard (headlands included) in the rendered view.
VIEW_MARGIN = 0.5
#: Outline of the goal disc (RGB) and its width in pixels.
GOAL_COLOUR = (30, 160, 60)
GOAL_LINE_PX = 2


class TrunkFields:
    """Slices inside one trunk slot of the ``trunks`` block (agent's frame)."""

    rel_position = slice(0, 2)  # trunk centre - own midpoint (m)
    radius = slice(2, 3)  # trunk radius (m)
    distance = slice(3, 4)  # exact distance from the own segment to the trunk's surface (m)
    present = slice(4, 5)  # 1 for a trunk, 0 for an empty slot (all zeros)
    size = 5
    low = (-np.inf, -np.inf, 0.0, -np.inf, 0.0)
    high = (np.inf, np.inf, np.inf, np.inf, 1.0)


TRUNK = TrunkFields()


def rotate_into(vec: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """World vectors ``[N, ..., 2]`` in the frames of bars at body ``angle`` (N,)."""
    cos, sin = np.cos(angle), np.sin(angle)
    shape = (len(angle),) + (1,) * (vec.ndim - 2)
    cos, sin = cos.reshape(shape), sin.reshape(shape)
    return np.stack((cos * vec[..., 0] + sin * vec[..., 1], cos * vec[..., 1] - sin * vec[..., 0]), axis=-1)


class Orchard(Scenario):
    """Aggregation among tree rows: the spawn is scattered over the corridors."""

    uses_spawn_size: ClassVar[bool] = False
    preset: ClassVar[dict] = {"n_bars": 10, "max_cycles": 1000}
    params: ClassVar[type] = OrchardParams
    embodiment_presets: ClassVar[dict] = {"unicycle": {"repulsion": 0.1}}
    #: Metrics whose final value an evaluation puts in its episode summary.
    summary_metrics: ClassVar[tuple[str, ...]] = ("static_collisions", "min_trunk_clearance")
    transit: ClassVar[bool] = False

    def __init__(self, config):
        super().__init__(config)
        cfg = config
        # the layout without jitter or gaps: rows, corridors, headlands
        self.frame: OrchardLayout = self._plant(np.random.default_rng(0), jitter=0.0, gaps=0.0)
        fields = {"trunks": cfg.observed_trunks * TRUNK.size}
        if self.transit:
            fields["goal"] = 2
            fields["row_direction"] = 2
        self.observation_fields = fields
        self.cell = cfg.trunk_sensing_radius + float(np.max(cfg.half_lengths)) + cfg.trunk_radius
        self.reach = cfg.trunk_sensing_radius - cfg.contact_radius
        self._contact_radius = cfg.contact_radius  # a config property computed per read: once, for every step
        self._reward_scale = cfg.reward_scale
        corridors = self.frame.corridors_y  # the goal faces the middle corridor (the northern of two middle ones)
        self.goal = np.array(
            [self.frame.row_end + cfg.trunk_radius + 0.5 * cfg.headland, corridors[len(corridors) // 2]]
        )
        # the episode's trunks, their index and the kernels' (ints, floats) of it (``trunk_params``)
        self._cached: tuple[StaticBodies, TrunkIndex, tuple[np.ndarray, np.ndarray]] | None = None
        self._h = cfg.half_lengths
        self.compiled = backend_name() == "numba"  # the compiled trunk kernel (else numpy, the reference)
        # the trunk kernel's scalars (rho, sensing radius, contact radius, gain, reach, floor), read once
        self._kernel_scalars = (cfg.trunk_radius, cfg.trunk_sensing_radius, self._contact_radius,
                                cfg.trunk_repulsion, self.reach, cfg.clearance_floor)  # fmt: skip
        # the compiled step's outputs, written in place every step: the block (the env copies it into the
        # observations), the reward's drop, and two phi arrays taken in turn (phi now; the other: phi before)
        n = cfg.n_bars
        self._out_block, self._out_drop = np.empty((n, cfg.observed_trunks * TRUNK.size)), np.empty(n)
        self._out_phi = (np.empty(n), np.empty(n))
        self._reset_episode()

    @classmethod
    def check_config(cls, cfg) -> None:
        """Refuse what the orchard cannot run: every reset must plant, spawn and accept its own poses."""
        trunks = cfg.orchard_rows * cfg.trees_per_row
        if trunks > MAX_TRUNKS:
            raise ValueError(
                f"orchard_rows={cfg.orchard_rows!r} x trees_per_row={cfg.trees_per_row!r} = {trunks} trunks is "
                f"invalid: at most MAX_TRUNKS = {MAX_TRUNKS} (each reset inserts every trunk into the physics)"
            )
        # the spacing (jittered trunks never touch), checked on a layout without gaps
        plant(np.random.default_rng(0), *cls._layout_args(cfg), cfg.trunk_jitter, 0.0, cfg.headland)
        reach = cfg.trunk_sensing_radius - cfg.contact_radius
        if reach <= cfg.clearance_floor:
            raise ValueError(
                f"trunk_sensing_radius={cfg.trunk_sensing_radius!r} is invalid: must exceed contact_radius + "
                f"clearance_floor = {cfg.contact_radius + cfg.clearance_floor!r}"
            )
        if cfg.spawn_connected:
            raise ValueError(
                f"spawn_connected=True is invalid with scenario={cfg.scenario!r}: the orchard spawns bars scattered "
                "among the trunks and cannot grow a connected spawn; use spawn_connected=False"
            )
        default_size = type(cfg).__dataclass_fields__["spawn_size"].default
        if cfg.spawn_size != default_size:
            raise ValueError(
                f"spawn_size={cfg.spawn_size!r} is invalid with scenario={cfg.scenario!r}: the orchard spawns in its "
                f"corridors or headland, not in a square; leave spawn_size at {default_size!r} and size the orchard "
                "(orchard_rows, trees_per_row, row_spacing, tree_spacing, headland)"
            )
        h = float(np.max(cfg.half_lengths))
        half_rows = 0.5 * (cfg.trees_per_row - 1) * cfg.tree_spacing
        extent = max(half_rows + cfg.trunk_radius + cfg.headland, 0.5 * (cfg.orchard_rows - 1) * cfg.row_spacing) + h
        if extent > cfg.max_position:
            raise ValueError(
                f"the orchard (orchard_rows={cfg.orchard_rows!r}, trees_per_row={cfg.trees_per_row!r}, "
                f"row_spacing={cfg.row_spacing!r}, tree_spacing={cfg.tree_spacing!r}, headland={cfg.headland!r}) "
                f"reaches {extent:.6g} m from the origin: spawned bars must stay within "
                f"BarSwarmConfig.max_position = {cfg.max_position:.6g} m; shrink the orchard"
            )
        cls._check_spawn_region(cfg, h)

    @classmethod
    def _check_spawn_region(cls, cfg, h: float) -> None:
        """Aggregation: the corridors must have a length to spawn along (two trees per row at least)."""
        if cfg.trees_per_row < 2:
            raise ValueError(
                f"trees_per_row={cfg.trees_per_row!r} is invalid with scenario={cfg.scenario!r}: must be >= 2 "
                "(the bars spawn along the corridors, which run from the first tree to the last)"
            )

    @staticmethod
    def _layout_args(cfg):
        return cfg.orchard_rows, cfg.trees_per_row, cfg.row_spacing, cfg.tree_spacing, cfg.trunk_radius

    def _plant_args(self):
        return self._layout_args(self.config)

    def _plant(self, rng, jitter: float, gaps: float) -> OrchardLayout:
        return plant(rng, *self._plant_args(), jitter, gaps, self.config.headland)

    def _reset_episode(self) -> None:
        self._cycle = -1
        self._phi_now = self._phi_prev = None
        self._clearance = np.inf
        self._min_clearance = np.inf
        self._goal_reached = False
        self._success_cycle = None
        self._block = None
        self._drop = None  # the reward's barrier term of the step: (phi before - phi now) * reward_scale

    # --------------------------------------------------------------- episode
    def static_bodies(self, rng):
        cfg = self.config
        layout = self._plant(rng, cfg.trunk_jitter, cfg.gap_probability)
        return StaticBodies.discs(layout.trunks, cfg.trunk_radius)

    def index(self, statics: StaticBodies) -> TrunkIndex:
        """The grid index of ``statics``' trunk centres (built once per episode)."""
        return self._indexed(statics)[0]

    def _indexed(self, statics: StaticBodies) -> tuple[TrunkIndex, tuple[np.ndarray, np.ndarray]]:
        """The grid index of ``statics`` and the kernels' ``trunk_params`` of it (built once per episode)."""
        if self._cached is None or self._cached[0] is not statics:
            index = TrunkIndex(statics.a, self.cell)
            params = trunk_params(KERNEL_COLUMNS, index, self._kernel_scalars, self._reward_scale)
            self._cached = (statics, index, params)
        return self._cached[1:]

    def spawn_boxes(self) -> np.ndarray:
        """(B, 4) boxes (x_min, x_max, y_min, y_max) the spawned midpoints are drawn in: the corridors."""
        f, cfg = self.frame, self.config
        free = 0.5 * cfg.row_spacing - cfg.trunk_radius - cfg.trunk_jitter
        y = f.corridors_y
        return np.column_stack((np.full_like(y, f.row_start), np.full_like(y, f.row_end), y - free, y + free))

    def spawn_clearance(self) -> float:
        """Least gap (m) between a spawned bar's body and a trunk's surface: half of spawn_gap."""
        return 0.5 * self.config.spawn_gap

    def sample_poses(self, rng, first_clear, statics):
        """Uniform in the spawn boxes, each bar ``spawn_gap`` from the placed ones and clear of the trunks."""
        cfg = self.config
        h = cfg.half_lengths
        boxes = self.spawn_boxes()
        area = (boxes[:, 1] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 2])
        index = self.index(statics)
        need = cfg.contact_radius + self.spawn_clearance()

        def draw(k: int) -> np.ndarray:
            box = boxes[rng.choice(len(boxes), _BATCH, p=area / area.sum())]
            cand = np.column_stack(
                (
                    rng.uniform(box[:, 0], box[:, 1]),
                    rng.uniform(box[:, 2], box[:, 3]),
                    rng.uniform(-HALF_PI, HALF_PI, _BATCH),
                )
            )
            ids, _ = nearest_trunks(cand, np.full(_BATCH, h[k]), index, cfg.trunk_radius, need, 1)
            return cand[ids[:, 0] < 0]

        where = f"in scenario {cfg.scenario!r} among the trunks"
        poses = place_one_by_one(
            cfg, draw, first_clear, where, "lower n_bars or spawn_gap, or widen row_spacing / headland"
        )
        check_clear_of_statics(poses, statics, cfg, what=f"scenario {cfg.scenario!r}: spawned poses")
        return poses

    def begin_episode(self, statics, poses) -> None:
        super().begin_episode(statics, poses)
        self.index(statics)
        self._reset_episode()

    # -------------------------------------------------------------- per step
    def observation_bounds(self):
        cfg = self.config
        low = np.tile(np.array(TRUNK.low, dtype=np.float32), cfg.observed_trunks)
        high = np.tile(np.array(TRUNK.high, dtype=np.float32), cfg.observed_trunks)
        if self.transit:  # goal (m), then the rows' direction (a unit vector)
            low = np.concatenate((low, np.full(2, -np.inf, dtype=np.float32), np.full(2, -1.0, dtype=np.float32)))
            high = np.concatenate((high, np.full(2, np.inf, dtype=np.float32), np.full(2, 1.0, dtype=np.float32)))
        return low, high

    def trunk_view(self, pos, angle):
        """(ids, distances (N, M), block (N, M, TRUNK.size), barrier (N,), least first-slot distance) of the
        observed trunks."""
        cfg = self.config
        index = self.index(self.statics)
        args = (cfg.trunk_radius, cfg.trunk_sensing_radius)
        barrier = (cfg.trunk_repulsion, self.reach, cfg.clearance_floor)
        n, m = len(pos), cfg.observed_trunks
        if self.compiled:
            ids, dist = np.empty((n, m), np.int64), np.empty((n, m))
            return (ids, dist) + self._compiled_slots(pos, angle, ids, dist)
        ids, dist = nearest_trunks(np.column_stack((pos, angle)), self._h, index, *args, m)
        present = ids >= 0
        rel = rotate_into(index.centres[np.where(present, ids, 0)] - pos[:, None], angle)
        block = np.zeros((n, m, TRUNK.size))
        block[..., TRUNK.rel_position] = np.where(present[..., None], rel, 0.0)
        block[..., TRUNK.radius] = np.where(present, cfg.trunk_radius, 0.0)[..., None]
        block[..., TRUNK.distance] = np.where(present, dist, 0.0)[..., None]
        block[..., TRUNK.present] = present[..., None]
        phi = trunk_barrier(dist - self._contact_radius, *barrier)[0].sum(axis=1)
        return ids, dist, block, phi, float(dist[:, 0].min())

    def _compiled_slots(self, pos, angle, ids, dist):
        """(block (N, M, TRUNK.size), barrier (N,), least first-slot distance) by the trunk kernel, which also
        fills ``ids`` and ``dist`` (N, M)."""
        index, (ints, floats) = self._indexed(self.statics)
        block, phi = np.empty(ids.shape + (TRUNK.size,)), np.empty(len(pos))
        nearest = trunk_slots(pos, angle, self._h, ints, index.centres, floats, ids, dist, block, phi)
        return block, phi, nearest

    def _compiled_state_slots(self, state, prev):
        """(block (N, M * TRUNK.size), phi, drop, nearest) of the bars' rows of the world's ``state`` in one kernel call
        (``trunk_slots_of_state``: the kernel reads the columns itself), ``drop`` the reward's barrier term
        against ``prev``, the last step's phi (None: a zero drop, the episode's first update).

        The arrays are the scenario's own, overwritten by the next call: phi goes into the one of the two phi
        arrays that is not ``prev``."""
        index, (ints, floats) = self._indexed(self.statics)
        first, second = self._out_phi
        phi = second if prev is first else first
        block, drop = self._out_block, self._out_drop
        nearest = trunk_slots_of_state(state, self._h, ints, index.centres, floats, phi if prev is None else prev,
                                       block, phi, drop)  # fmt: skip
        return block, phi, drop, nearest

    def update(self, swarm):
        """The observed trunks (and goal) of the step, the clearance record, the potential phi now and the
        reward's barrier term (its drop since the last step, times ``reward_scale``)."""
        state, prev = swarm.state, self._phi_now
        if self.compiled:  # one kernel call: the step keeps the block (N, M * TRUNK.size), phi and its drop
            block, phi, drop, nearest = self._compiled_state_slots(state, prev)
        else:
            *_, block, phi, nearest = self.trunk_view(state[:, :2], state[:, ANGLE])
            block, drop = block.reshape(len(state), -1), None
        self._clearance = clearance = nearest - self._contact_radius
        self._min_clearance = min(self._min_clearance, clearance)
        self._cycle += 1
        if self.transit:  # the goal and the rows' direction after the trunks, the goal attraction in phi
            cfg, n = self.config, len(state)
            pos, angle = state[:, :2], state[:, ANGLE]
            to_goal = self.goal - pos
            parts = (block, rotate_into(to_goal, angle),
                     rotate_into(np.broadcast_to([1.0, 0.0], (n, 2)), angle))  # fmt: skip
            phi = phi + goal_potential(-to_goal, cfg.goal_attraction, cfg.goal_smoothing, cfg.goal_lateral_weight)[0]
            drop = None  # the kernel's drop is the trunks' alone
            self._check_goal(state, swarm.theta)
            self._block = np.concatenate(parts, axis=1)
        else:
            self._block = block
        self._phi_prev = phi if prev is None else prev
        self._phi_now = phi
        if drop is None:
            drop = self._phi_prev - phi
            if self._reward_scale != 1.0:  # times 1.0 changes no bit: skipped
                drop *= self._reward_scale
        self._drop = drop

    def add_position_noise(self, obs, own_half_length, sigma, rng) -> None:
        """Noise on every trunk slot's relative position; its distance recomputed from the noisy centre."""
        n, cols = len(obs), self.observation_slices(obs.shape[1] - self.observation_size)["trunks"]
        block = obs[:, cols].astype(float).reshape(n, -1, TRUNK.size)
        present = block[..., TRUNK.present] > 0.5  # (N, M, 1)
        rel = block[..., TRUNK.rel_position] + sigma * rng.standard_normal(block.shape[:2] + (2,))
        own = np.zeros(block.shape[:2] + (3,))  # own pose in its own frame: midpoint 0, along x
        d = segment_disc_distance(own, own_half_length, rel, block[..., TRUNK.radius][..., 0])
        block[..., TRUNK.rel_position] = np.where(present, rel, 0.0)
        block[..., TRUNK.distance] = np.where(present, d[..., None], 0.0)
        obs[:, cols] = block.reshape(n, -1)

    def observation_block(self, swarm):
        """``trunks`` (and for transit ``goal``, ``row_direction``) of the step, from ``update``."""
        return self._block

    def reward(self, swarm):
        """The paper's reward plus the drop of the agent's trunk barrier (and goal attraction), times reward_scale."""
        reward = super().reward(swarm)  # a new array: the barrier's drop (``update``'s) is added in place
        reward += self._drop
        return reward

    def metrics(self, swarm):
        out = super().metrics(swarm)
        out["trunk_clearance"] = self._clearance
        out["min_trunk_clearance"] = self._min_clearance
        return out

    # ---------------------------------------------------------------- render
    def view(self):
        f, cfg = self.frame, self.config
        length = (f.row_end - f.row_start) + 2.0 * (cfg.trunk_radius + cfg.headland)
        width = 2.0 * (f.half_width + cfg.trunk_radius)
        return np.zeros(2), max(length, width) + 2.0 * VIEW_MARGIN


class OrchardAggregate(Orchard):
    """``orchard_aggregate``: the preset of the aggregation task among the rows."""


class OrchardTransit(Orchard):
    """``orchard_transit``: from the west headland to the goal disc in the east headland, aggregated."""

    preset: ClassVar[dict] = {"n_bars": 10, "max_cycles": 1500}
    summary_metrics: ClassVar[tuple[str, ...]] = Orchard.summary_metrics + ("success", "time_to_goal")
    transit: ClassVar[bool] = True

    @classmethod
    def _check_spawn_region(cls, cfg, h: float) -> None:
        """Transit: the bars start wholly inside the west headland and can end wholly inside the goal disc."""
        need = 2.0 * h + cfg.trunk_jitter
        if cfg.headland <= need:
            raise ValueError(
                f"headland={cfg.headland!r} is invalid with scenario={cfg.scenario!r}: must exceed the longest bar "
                f"plus trunk_jitter, 2 max(half_length) + trunk_jitter = {need!r} (the bars spawn wholly inside it)"
            )
        if cfg.goal_radius < h:
            raise ValueError(
                f"goal_radius={cfg.goal_radius!r} is invalid: must be >= the longest half_length {h!r}, "
                "or no bar fits wholly inside the goal disc and the transit can never succeed"
            )

    def spawn_boxes(self) -> np.ndarray:
        """The west headland, less a half length at its ends (the bars start wholly inside it)."""
        cfg = self.config
        x0, x1, y0, y1 = self.frame.headland_box(-1)
        h = float(np.max(cfg.half_lengths))
        return np.array([[x0 + h, x1 - h - cfg.trunk_jitter, y0, y1]])

    def in_goal(self, state, theta) -> np.ndarray:
        """(N,) bool: both ends of the bar lie inside the goal disc."""
        u = np.column_stack((np.cos(theta), np.sin(theta))) * self.config.half_lengths[:, None]
        r = self.config.goal_radius
        rel = state[:, :2] - self.goal
        return (np.hypot(*(rel + u).T) <= r) & (np.hypot(*(rel - u).T) <= r)

    def _check_goal(self, state, theta) -> None:
        cfg = self.config
        reached = bool(self.in_goal(state, theta).all())
        if reached:
            reached = pair_distance_extremes(state, theta, cfg)[1] <= cfg.aggregation_diameter
        self._goal_reached = reached
        if reached and self._success_cycle is None:
            self._success_cycle = self._cycle

    def metrics(self, swarm):
        out = super().metrics(swarm)
        done = self._success_cycle is not None
        out["goal_reached"] = self._goal_reached
        out["success"] = float(done)
        out["time_to_goal"] = self._success_cycle * self.config.dt if done else float("inf")
        return out

    def render_extras(self, pg, canvas, to_px) -> None:
        super().render_extras(pg, canvas, to_px)
        centre = to_px(self.goal[None])[0]
        pg.draw.circle(canvas, GOAL_COLOUR, centre, self.config.goal_radius * to_px.scale, GOAL_LINE_PX)


SCENARIO = OrchardAggregate
