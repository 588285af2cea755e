"""The pymunk world: rigid bars, velocity actuators and contact bookkeeping.

Each bar is a dynamic body carrying a capsule of radius ``bar_radius``
(a rounded ``pymunk.Poly`` box of almost zero width) in a top-down world (no gravity). It is driven like the tank of
pymunk's ``examples/tank.py``: a kinematic control body whose velocity is the
command, coupled to the bar by a PivotJoint (bounded force) and a GearJoint
(bounded torque), both with ``max_bias = 0`` so that they act on velocity only.
Bars that touch push each other with bounded force and never teleport.

The contact solver is set from the bodies' thickness, not left at pymunk's defaults
(0.1 m of overlap left uncorrected, more than a bar's 0.04 m): ``collision_slop`` is
``contact_slop`` of the thinnest radius and ``collision_bias`` removes
``contact_correction`` of the remaining overlap every physics step. With the config's
anti-tunnelling and actuator rules (``max_step_travel``, ``actuator_push``) bars never
cross (docs/physics-guarantees.md).

Contacts between distinct agents are counted with pymunk 7's
``space.on_collision``: the ``begin`` that brings a pair of agents from no
contact to contact is one collision event. A scenario's static bodies (walls,
trunks: ``World.add_static_bodies``) are counted apart, per (agent, static body)
pair, in ``static_events`` and ``touching_static``; the agent-agent records never
include them.

Bodies are added in a fixed order (all bars first), so pymunk's batch API
returns bar k at row k. ``World`` holds what every embodiment shares: the space,
contact bookkeeping, batch state I/O, and the one builder of a bar (``add_bar``) and of
a velocity actuator (``add_actuator``). The embodiments' worlds (``embodiments.bar.BarWorld``,
``embodiments.unicycle.world.UnicycleWorld``) build on it; ``make_world`` builds the configured one
(the config's ``embodiment_model``).
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as batch

from .columns import ANGLE, OMEGA, VX, VY, X, Y  # noqa: F401  (re-exported: the state's columns)
from .config import CORE_THICKNESS, BarSwarmConfig

#: Not a setting: the contact guarantees (docs/physics-guarantees.md) assume contacts that do not
#: bounce; a restitution above 0 would throw touching bars apart faster than they were driven.
BAR_ELASTICITY = 0.0
#: Collision category of the bars: bars touch bars. An embodiment's other bodies take another bit
#: (the unicycle's robots: ``embodiments.unicycle.world.ROBOT_CATEGORY``).
BAR_CATEGORY = 0b01
#: A scenario's static bodies touch every agent body, whatever its category (``World.add_static_bodies``).
STATIC_CATEGORY = 0b100
#: What a static body's shape touches: every category but its own.
STATIC_MASK = pymunk.ShapeFilter.ALL_MASKS() & ~STATIC_CATEGORY
_FIELDS = batch.BodyFields
_READ = _FIELDS.POSITION | _FIELDS.ANGLE | _FIELDS.VELOCITY | _FIELDS.ANGULAR_VELOCITY
#: What a world's command buffer writes to every body (``batch.set_space_bodies``): (vx, vy, omega).
WRITE_FIELDS = _FIELDS.VELOCITY | _FIELDS.ANGULAR_VELOCITY


def _probe_read_columns() -> np.ndarray:
    """Where the batch API puts x, y, angle, vx, vy, omega: pymunk 7.4 moved the angle first."""
    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    body.position, body.angle, body.velocity, body.angular_velocity = (1.0, 2.0), 3.0, (4.0, 5.0), 6.0
    space.add(body)
    buffer = batch.Buffer()
    batch.get_space_bodies(space, _READ, buffer)
    row = list(np.frombuffer(buffer.float_buf()))
    return np.array([row.index(v) for v in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)])


def _check_write_order() -> None:
    """The command buffer is written as (vx, vy, omega); fail loudly if a pymunk version changes that."""
    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    space.add(body)
    values = np.array([7.0, 8.0, 9.0])
    buffer = batch.Buffer()
    buffer.set_float_buf(values)
    batch.set_space_bodies(space, WRITE_FIELDS, buffer)
    if (tuple(body.velocity), body.angular_velocity) != ((7.0, 8.0), 9.0):
        raise RuntimeError(f"pymunk {pymunk.version}: unexpected batch write order; barswarm needs an update")


_READ_COLUMNS = _probe_read_columns()
_check_write_order()


def physics_stepper(space: pymunk.Space):
    """``space.step`` for a space whose bodies, shapes and joints are all added and whose callbacks add none.

    ``Space.step`` wraps chipmunk's ``cpSpaceStep`` in bookkeeping for bodies added since the
    last step and for additions, removals and post-step callbacks made inside collision
    callbacks; barswarm's worlds do none of these after the first step, and the bookkeeping
    cost 20 % of a 10-bar physics step. Steps through ``cpSpaceStep`` directly when this
    pymunk exposes it (and the space is not threaded), through ``Space.step`` otherwise.
    """
    raw_step = getattr(getattr(pymunk, "_chipmunk", None), "lib", None)
    raw_step = getattr(raw_step, "cpSpaceStep", None)
    handle = getattr(space, "_space", None)
    if raw_step is None or handle is None or space.threaded:
        return space.step

    def step(dt: float) -> None:
        if space._bodies_to_check or space._add_later or space._remove_later or space._post_step_callbacks:
            space.step(dt)  # pymunk's own checks and deferred work, then the fast path again
        else:
            raw_step(handle, dt)

    return step


def _batched_iteration(space: pymunk.Space, fields: batch.BodyFields, buffer: batch.Buffer, visitor: str):
    """The pieces of one batched body iteration of pymunk, its record allocated once; None when not exposed.

    ``(each, handle, visit, data, floats, ints)``: calling ``each(handle, visit, data)`` runs the
    C iterator ``visitor`` over every body with ``buffer``'s arrays, as ``batch.get_space_bodies``
    and ``batch.set_space_bodies`` do after allocating such a record on every call. None when this
    pymunk does not expose the pieces (its cffi ``ffi``/``lib``, the iterator, the space's handle).
    """
    ffi, lib, handle = getattr(batch, "ffi", None), getattr(batch, "lib", None), getattr(space, "_space", None)
    if ffi is None or handle is None or not hasattr(lib, visitor):
        return None
    try:  # private pieces: a pymunk release that renames one (a buffer array, the record's type) gets the public call
        data = ffi.new("pmBatchedData *")
        data.fields = fields.value
        data.floatArray, data.intArray = floats, ints = buffer._float_arr, buffer._int_arr
        return lib.cpSpaceEachBody, handle, ffi.addressof(lib, visitor), data, floats, ints
    except Exception:
        return None


def body_reader(space: pymunk.Space, fields: batch.BodyFields, buffer: batch.Buffer):
    """A function that refills ``buffer`` with ``fields`` of every body: ``batch.get_space_bodies`` after a clear.

    ``get_space_bodies`` allocates its iteration record on every call; the record here is
    allocated once. Through ``get_space_bodies`` itself when this pymunk does not expose the
    pieces (``_batched_iteration``).
    """
    pieces = _batched_iteration(space, fields, buffer, "pmSpaceBodyGetIteratorFuncBatched")
    if pieces is None:

        def read_batch() -> None:
            buffer.clear()
            batch.get_space_bodies(space, fields, buffer)

        return read_batch
    each, handle, visit, data, floats, ints = pieces

    def read() -> None:
        floats.num = ints.num = 0  # Buffer.clear
        each(handle, visit, data)

    read.record = data  # the iteration record lives as long as the function
    read.floats = floats  # pymunk's float array: ``World.state`` keeps a view of it while it does not move
    return read


def body_writer(space: pymunk.Space, fields: batch.BodyFields, buffer: batch.Buffer):
    """A function that writes ``buffer``'s rows (``fields``) to every body: ``batch.set_space_bodies`` with its
    iteration record allocated once (it allocates one, and reads the fields' enum value, on every call).

    Through ``set_space_bodies`` itself when this pymunk does not expose the pieces.
    """
    pieces = _batched_iteration(space, fields, buffer, "pmSpaceBodySetIteratorFuncBatched")
    if pieces is None:

        def write_batch() -> None:
            batch.set_space_bodies(space, fields, buffer)

        return write_batch
    each, handle, visit, data, floats, _ = pieces

    def write() -> None:
        rows = floats.num
        floats.num = 0  # set_space_bodies: the iteration reads from the array's start
        each(handle, visit, data)
        floats.num = rows

    write.record = data  # the iteration record lives as long as the function
    return write


def bar_shape(body: pymunk.Body, h: float, radius: float, agent: int, friction: float) -> pymunk.Shape:
    """The collision shape of a bar: a capsule of half length h and radius ``radius``.

    A box CORE_THICKNESS wide rounded by radius - CORE_THICKNESS / 2 (its flat sides at
    ``radius`` from the bar's axis, so contact starts at segment distance 2 * radius), not
    pymunk.Segment: segment-segment collision in pymunk 7 misses colinear contacts
    (end-to-end bars on one line pass through).
    """
    shape = pymunk.Poly.create_box(body, (2.0 * h, CORE_THICKNESS), radius=radius - 0.5 * CORE_THICKNESS)
    shape.friction = friction
    shape.elasticity = BAR_ELASTICITY
    # an agent's own shapes never collide; bars collide with bars only (robots run under them)
    shape.filter = pymunk.ShapeFilter(group=agent + 1, categories=BAR_CATEGORY, mask=BAR_CATEGORY)
    return shape


class World:
    """A pymunk space with contact bookkeeping per pair of agents and batch state I/O.

    An embodiment's world adds its bodies (bars first, with ``add_bar``; actuators with
    ``add_actuator``; other bodies with ``_register``) and provides ``set_poses(poses)``,
    ``command_buffer`` (what its ``Embodiment.commands`` fills) and ``advance()`` (one
    control period of physics).
    """

    def __init__(self, config: BarSwarmConfig):
        self.config = config
        self.n = config.n_bars
        self.half_lengths = config.half_lengths  # (N,), once: the config's property builds a new array per call
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        # pymunk's defaults (0.1 m of uncorrected overlap) exceed a bar's thickness
        self.space.collision_slop = config.collision_slop
        self.space.collision_bias = config.collision_bias
        # a crowd pressed together passes a push on one layer of bars per solver iteration
        self.space.iterations = config.contact_iterations
        self.physics_step = physics_stepper(self.space)
        self._shape_agent: dict[pymunk.Shape, int] = {}
        # parked bars (angle 0) a bar length plus a thickness apart do not overlap
        self._parking_spacing = 2.0 * (float(np.max(config.half_lengths)) + 2.0 * config.bar_radius)
        self._contacts: dict[tuple[int, int], int] = {}
        self.space.on_collision(begin=self._begin, separate=self._separate)
        self._read_buffer = batch.Buffer()
        self._fill_read_buffer = body_reader(self.space, _READ, self._read_buffer)
        self._read_floats = getattr(self._fill_read_buffer, "floats", None)  # None: a new view every read
        self._read_at, self._read_rows = None, None  # ``state``'s view of the bars' rows and where it points
        self._writers: dict[batch.Buffer, object] = {}  # World.write's body_writer of each buffer
        self.step_events: list[tuple[int, int]] = []
        # static bodies (scenario plug-in): (agent, static body) pairs, apart from agent pairs
        self._shape_static: dict[pymunk.Shape, int] = {}
        self._static_contacts: dict[tuple[int, int], int] = {}
        self.static_events: list[tuple[int, int]] = []

    def _register(self, body: pymunk.Body, shape: pymunk.Shape, agent: int) -> None:
        """Add an agent's body and shape, parked at the agent's own spot on a line until ``set_poses``.

        Shapes added on top of each other would make pymunk's spatial index record every
        overlapping pair: memory and time that grow as N^2 with the number of bars.
        """
        body.position = (agent * self._parking_spacing, 0.0)
        self.space.add(body, shape)
        self._shape_agent[shape] = agent

    def add_bar(self, k: int, h: float) -> pymunk.Body:
        """Add bar k (half length ``h``): a dynamic body with its capsule, parked until ``set_poses``."""
        cfg = self.config
        body = pymunk.Body(cfg.bar_mass, pymunk.moment_for_segment(cfg.bar_mass, (-h, 0), (h, 0), cfg.bar_radius))
        self._register(body, bar_shape(body, h, cfg.bar_radius, k, cfg.bar_friction), k)
        return body

    def add_actuator(self, body: pymunk.Body, max_force: float, max_torque: float) -> pymunk.Body:
        """Drive ``body`` by a kinematic control body through a PivotJoint (``max_force``) and a GearJoint
        (``max_torque``), both with ``max_bias = 0`` (velocity only); return the control body."""
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = max_force
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = max_torque
        self.space.add(control, pivot, gear)
        return control

    def write(self, buffer: batch.Buffer) -> None:
        """Write a (bodies, 3) float buffer of (vx, vy, omega) to every body, in the order they were added
        (through a ``body_writer`` per buffer)."""
        writer = self._writers.get(buffer)
        if writer is None:
            writer = self._writers[buffer] = body_writer(self.space, WRITE_FIELDS, buffer)
        writer()

    # ------------------------------------------------ static bodies (scenario plug-in)
    def add_static_bodies(self, statics) -> None:
        """Add a scenario's ``StaticBodies`` as static shapes that every agent shape collides with.

        Each capsule becomes a ``pymunk.Segment`` (a ``pymunk.Circle`` for a disc) of the
        bars' material on the space's static body; static body s is row s of ``statics``.
        Call after the agents are built (their collision masks gain ``STATIC_CATEGORY``).
        """
        for shape in self._shape_agent:
            f = shape.filter
            shape.filter = pymunk.ShapeFilter(group=f.group, categories=f.categories, mask=f.mask | STATIC_CATEGORY)
        body = self.space.static_body  # a body of the space from now on: the batch API writes it too
        self._pad_write_buffer()
        for s, (a, b, radius) in enumerate(zip(statics.a, statics.b, statics.radius)):
            if np.array_equal(a, b):
                shape = pymunk.Circle(body, float(radius), offset=(float(a[0]), float(a[1])))
            else:
                shape = pymunk.Segment(body, tuple(map(float, a)), tuple(map(float, b)), float(radius))
            shape.friction = self.config.bar_friction
            shape.elasticity = BAR_ELASTICITY
            shape.filter = pymunk.ShapeFilter(categories=STATIC_CATEGORY, mask=STATIC_MASK)
            self.space.add(shape)
            self._shape_static[shape] = s

    def _pad_write_buffer(self) -> None:
        """Give the space's static body a row of zeros at the end of the command buffer.

        pymunk's ``set_space_bodies`` writes every body of the space in its own order
        (dynamic bodies, then static and kinematic ones as added), reading one row per body
        from the buffer: without this row it would read past the buffer's end and give the
        static body (and so every contact with it) whatever memory lies there.
        ``command_buffer`` keeps its shape (a view of the first rows).
        """
        rows = len(self._write)
        full = np.zeros((rows + 1,) + self._write.shape[1:])
        full[:rows] = self._write
        self._write = full[:rows]
        self._write_buffer.set_float_buf(full)
        if len(self.read()) != rows + 1:
            raise RuntimeError(
                f"pymunk {pymunk.version}: the static body is not the last batch row; barswarm needs an update"
            )

    def _static_pair(self, arbiter: pymunk.Arbiter):
        """(agent, static body) of a contact between an agent's shape and a static shape, else None."""
        first, second = arbiter.shapes
        if first in self._shape_static:
            first, second = second, first
        agent, static = self._shape_agent.get(first), self._shape_static.get(second)
        return None if agent is None or static is None else (agent, static)

    def _static_begin(self, arbiter: pymunk.Arbiter) -> None:
        pair = self._static_pair(arbiter)
        if pair is not None:
            count = self._static_contacts.get(pair, 0)
            self._static_contacts[pair] = count + 1
            if count == 0:  # a new contact of this agent with this static body
                self.static_events.append(pair)

    def _static_separate(self, arbiter: pymunk.Arbiter) -> None:
        pair = self._static_pair(arbiter)
        if pair is not None and pair in self._static_contacts:
            self._static_contacts[pair] -= 1
            if self._static_contacts[pair] <= 0:
                del self._static_contacts[pair]

    @property
    def touching_static(self):
        """(agent, static body) pairs in contact now."""
        return self._static_contacts.keys()

    # ----------------------------------------------------------------- contacts
    def _pair(self, arbiter: pymunk.Arbiter):
        i, j = (self._shape_agent.get(s) for s in arbiter.shapes)
        if i is None or j is None or i == j:
            return None
        return (i, j) if i < j else (j, i)

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        pair = self._pair(arbiter)
        if pair is not None:
            count = self._contacts.get(pair, 0)
            self._contacts[pair] = count + 1
            if count == 0:  # a new contact between these two agents: one collision event
                self.step_events.append(pair)
        elif self._shape_static:
            self._static_begin(arbiter)

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        pair = self._pair(arbiter)
        if pair is not None and pair in self._contacts:
            self._contacts[pair] -= 1
            if self._contacts[pair] <= 0:
                del self._contacts[pair]
        elif pair is None and self._shape_static:
            self._static_separate(arbiter)

    @property
    def touching(self):
        """Pairs of agents (i < j) in contact now."""
        return self._contacts.keys()

    def clear_contacts(self) -> None:
        self._contacts.clear()
        self.step_events.clear()
        self._static_contacts.clear()
        self.static_events.clear()

    # -------------------------------------------------------------- state I/O
    def read(self) -> np.ndarray:
        """(x, y, angle, vx, vy, omega) of every body, in the order they were added."""
        self._fill_read_buffer()
        return np.frombuffer(self._read_buffer.float_buf()).reshape(-1, 6)[:, _READ_COLUMNS]

    def state(self) -> np.ndarray:
        """Bars' ``(x, y, angle, vx, vy, omega)``, shape (N, 6); angle unwrapped (a new array).

        The first N rows of ``read`` (bars are added first), without copying the other bodies' rows. The
        view of pymunk's array is made again whenever the array moved (pymunk grows it by reallocating).
        """
        self._fill_read_buffer()
        floats = self._read_floats
        at = None if floats is None else floats.arr
        if at is None or at != self._read_at:
            n = self.n
            self._read_rows = np.frombuffer(self._read_buffer.float_buf(), count=6 * n).reshape(n, 6)
            self._read_at = at
        return self._read_rows.take(_READ_COLUMNS, axis=1)


def make_world(config: BarSwarmConfig) -> World:
    """The world of the configured embodiment (``config.embodiment_model.make_world``; ``make_config`` resolves it)."""
    return config.embodiment_model.make_world(config)
