"""bench_step's physics floor replays the env's own physics: the same trajectory, the same static bodies, one
state read per step (what it measures, not how long it takes)."""

import numpy as np
import pytest

from benchmarks import bench_step


def recorded_case(scenario: str, topology: str) -> bench_step.Case:
    """A short recorded episode at N = 3 (the plain spawn, or bench_step's orchard of 220 trunks)."""
    return bench_step.Case(3, topology, "bar", "random", budget=0.0, min_steps=40, scenario=scenario)


def env_final_state(case: bench_step.Case) -> np.ndarray:
    case.env.reset(seed=0)
    for act in case.plan:
        case.env.step(act)
    return case.base._world.state()


@pytest.mark.parametrize("scenario", ["random", bench_step.ORCHARD["scenario"]])
@pytest.mark.parametrize("read", [True, False])
def test_floor_replays_the_envs_trajectory_and_reads_the_state_once_per_step(monkeypatch, scenario, read):
    case = recorded_case(scenario, "proximity")
    expected = env_final_state(case)
    original, worlds, reads = bench_step.make_world, [], []

    def make_world(config):  # the floor's world, its state reads counted
        world = original(config)
        state = world.state
        world.state = lambda: reads.append(1) or state()
        worlds.append(world)
        return world

    monkeypatch.setattr(bench_step, "make_world", make_world)
    seconds = bench_step.floor_time(case.base.config, case.start_poses, case.commands, read=read, statics=case.statics)
    assert seconds >= 0.0
    (world,) = worlds
    assert len(reads) == (len(case.commands) if read else 0)
    # the same world as the env's (bodies, bars' and trunks' shapes, joints), ending in the same state bit for bit
    env_space = case.base._world.space
    assert (len(world.space.bodies), len(world.space.shapes), len(world.space.constraints)) == (
        len(env_space.bodies), len(env_space.shapes), len(env_space.constraints)
    )
    assert len(world.space.shapes) == 3 + (220 if scenario != "random" else 0)
    assert np.array_equal(state_of(world), expected)


def state_of(world) -> np.ndarray:
    return type(world).state(world)
