"""physics_stepper: chipmunk's step without pymunk's per-call bookkeeping, and the same physics.

Oracle: pymunk's own ``Space.step``. Runs with contacts must match it bit for bit,
and the fast path must hand over to ``Space.step`` whenever pymunk has pending work.
"""

import numpy as np
import pymunk
import pytest

from barswarm_env import barswarm_v0
from barswarm_env.physics import physics_stepper

PUSH = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.2], [0.5, 0.0, 0.0]])
POSES = np.array([[0.0, 0.0, 0.0], [0.0, 0.3, 0.0], [1.5, 0.0, 1.0]])


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_same_trajectory_as_space_step(embodiment):
    fast, reference = (barswarm_v0.parallel_env(n_bars=3, embodiment=embodiment).unwrapped for _ in range(2))
    size = fast.action_space("bar_0").shape[0]
    for env in (fast, reference):
        env.reset(seed=0, options={"poses": POSES})  # every reset builds its world
    reference._world.physics_step = reference._world.space.step
    assert fast._world.physics_step != fast._world.space.step  # this pymunk has the fast path
    rng = np.random.default_rng(0)
    for t in range(60):
        act = PUSH[:, :size] if size == 3 and t < 30 else rng.uniform(-1, 1, (3, size))
        a, b = fast.step_array(act), reference.step_array(act)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(fast.state(), reference.state())
    if embodiment == "bar":
        assert fast.swarm_metrics()["collisions"] > 0  # the contact path ran


def test_pending_pymunk_work_goes_through_space_step():
    space = pymunk.Space()
    step = physics_stepper(space)
    body = pymunk.Body(1.0, 1.0)
    body.velocity = (1.0, 0.0)
    space.add(body, pymunk.Circle(body, 0.1))
    step(0.1)  # pymunk's wrapper runs its check of newly added bodies
    assert not space._bodies_to_check
    calls = []
    space.add_post_step_callback(lambda sp, key: calls.append(key), "key")
    step(0.1)
    assert calls == ["key"]
    step(0.1)
    assert body.position.x == pytest.approx(0.3)
    bad = pymunk.Body(0.0, 1.0)  # a dynamic body without mass: pymunk's own check must see it
    space.add(bad, pymunk.Circle(bad, 0.1))
    with pytest.raises(AssertionError, match=r"mass"):
        step(0.1)


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_body_reader_reads_what_get_space_bodies_reads(embodiment):
    """Oracle: pymunk's ``batch.get_space_bodies`` into a fresh buffer, after steps with contacts and many reads."""
    import pymunk.batch as batch

    from barswarm_env.physics import _READ, body_reader

    env = barswarm_v0.parallel_env(n_bars=3, embodiment=embodiment).unwrapped
    env.reset(seed=0, options={"poses": POSES})
    size = env.action_space("bar_0").shape[0]
    world = env._world
    mine = batch.Buffer()
    read = body_reader(world.space, _READ, mine)
    for _ in range(20):
        env.step_array(PUSH[:, :size] if size == 3 else np.full((3, size), 0.5))
        read()
        read()  # a second read replaces the first, as Buffer.clear + get_space_bodies does
        fresh = batch.Buffer()
        batch.get_space_bodies(world.space, _READ, fresh)
        np.testing.assert_array_equal(np.frombuffer(mine.float_buf()), np.frombuffer(fresh.float_buf()))
        np.testing.assert_array_equal(world.state(), world.read()[: world.n])


@pytest.mark.parametrize("embodiment", ["bar", "unicycle"])
def test_body_writer_writes_what_set_space_bodies_writes(embodiment):
    """Oracle: pymunk's ``batch.set_space_bodies`` on a twin world; then every body's velocity as pymunk reports
    it, and the buffer's row count left as it was (the world's own writes go through ``body_writer``)."""
    import pymunk.batch as batch

    from barswarm_env.physics import WRITE_FIELDS, body_writer

    envs = [barswarm_v0.parallel_env(n_bars=3, embodiment=embodiment).unwrapped for _ in range(2)]
    rng = np.random.default_rng(0)
    for env in envs:
        env.reset(seed=0, options={"poses": POSES})
    mine, theirs = envs[0]._world, envs[1]._world
    rows = len(mine.space.bodies)
    values = np.empty((rows, 3))
    buffer = batch.Buffer()
    buffer.set_float_buf(values)
    write = body_writer(mine.space, WRITE_FIELDS, buffer)
    for _ in range(5):
        values[:] = rng.uniform(-1, 1, values.shape)
        write()
        batch.set_space_bodies(theirs.space, WRITE_FIELDS, buffer)
        assert buffer._float_arr.num == 3 * rows
        got = [(tuple(b.velocity), b.angular_velocity) for b in mine.space.bodies]
        assert got == [(tuple(b.velocity), b.angular_velocity) for b in theirs.space.bodies]
        assert got[0] == ((values[0, 0], values[0, 1]), values[0, 2])
        for world in (mine, theirs):
            world.physics_step(world.config.physics_dt)


def test_a_pymunk_without_the_private_pieces_gets_the_public_batch_calls(monkeypatch):
    """A pymunk release that renames a private piece (here the iteration record's C type): the reader and the
    writer are ``batch.get_space_bodies`` / ``set_space_bodies`` themselves, and read and write what those do."""
    import pymunk.batch as batch

    from barswarm_env.physics import _READ, WRITE_FIELDS, _batched_iteration, body_reader, body_writer

    class RenamedRecord:  # batch.ffi, without the record type the pieces allocate
        def __init__(self, ffi):
            self._ffi = ffi

        def new(self, ctype, *args):
            if ctype == "pmBatchedData *":
                raise TypeError(f"unknown type {ctype!r}")
            return self._ffi.new(ctype, *args)

        def __getattr__(self, name):
            return getattr(self._ffi, name)

    env = barswarm_v0.parallel_env(n_bars=3).unwrapped
    env.reset(seed=0, options={"poses": POSES})
    space = env._world.space
    mine, values = batch.Buffer(), np.full((len(space.bodies), 3), 0.25)
    written = batch.Buffer()
    written.set_float_buf(values)
    with monkeypatch.context() as patch:
        patch.setattr(batch, "ffi", RenamedRecord(batch.ffi))
        assert _batched_iteration(space, _READ, mine, "pmSpaceBodyGetIteratorFuncBatched") is None
        read, write = body_reader(space, _READ, mine), body_writer(space, WRITE_FIELDS, written)
    read()
    fresh = batch.Buffer()
    batch.get_space_bodies(space, _READ, fresh)
    np.testing.assert_array_equal(np.frombuffer(mine.float_buf()), np.frombuffer(fresh.float_buf()))
    write()
    assert [(tuple(b.velocity), b.angular_velocity) for b in space.bodies] == [((0.25, 0.25), 0.25)] * len(values)


def test_state_follows_pymunk_array_when_it_moves():
    """``World.state`` keeps a view of pymunk's read array; oracle: ``World.read`` (a fresh view each call) and
    ``batch.get_space_bodies`` into a fresh buffer, before and after bodies added make pymunk reallocate it."""
    import pymunk.batch as batch

    from barswarm_env.physics import _READ, _READ_COLUMNS

    env = barswarm_v0.parallel_env(n_bars=3).unwrapped
    env.reset(seed=0, options={"poses": POSES})
    world = env._world
    first = world.state()
    before = world._read_at
    second = world.state()
    assert second is not first and not np.shares_memory(first, second)  # a new array every call
    for k in range(300):  # far more bodies than the array holds: pymunk grows it by reallocating
        body = pymunk.Body(1.0, 1.0)
        body.position = (100.0 + k, 50.0)
        world.space.add(body)
    for _ in range(3):  # the bars move: a view left on the freed array would show stale rows
        env.step_array(PUSH)
        state = world.state()
        fresh = batch.Buffer()
        batch.get_space_bodies(world.space, _READ, fresh)
        rows = np.frombuffer(fresh.float_buf()).reshape(-1, 6)[: world.n, _READ_COLUMNS]
        np.testing.assert_array_equal(state, rows)
        np.testing.assert_array_equal(state, world.read()[: world.n])
    assert not np.array_equal(state, first)
    assert world._read_at != before  # the array moved, and the view followed it
