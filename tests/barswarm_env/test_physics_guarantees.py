"""What the physics promises, end to end: bars never cross, penetration stays a bounded fraction
of their thickness at every accepted actuator strength, start validation agrees with contact
detection, and settings or poses that float64 cannot simulate are refused.

Penetration is 2 * bar_radius minus the exact segment distance (barswarm_env.geometry, checked
against shapely), as a fraction of the thickness 2 * bar_radius. The bound asserted is
``max_step_travel``: two bars closing head-on overlap by at most twice the anti-tunnelling
travel (max_step_travel * bar_radius each) before their contact acts.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import shapely

from barswarm_env import barswarm_v0, make_config
from barswarm_env.geometry import bar_distance
from barswarm_env.physics import make_world
from barswarm_env.sizing import sized_kwargs
from benchmarks.contact_drives import (
    PAIR_CASES,
    UNICYCLE_PAIR_CASES,
    crowd,
    crush,
    fast_accepted,
    fastest,
    largest_accepted,
    pair,
    trunk_pile,
)

CFG = make_config()
BOUND = CFG.max_step_travel  # stated bound on penetration / thickness
#: Stated bound on penetration / thickness for crowds at the default actuators (any size).
CROWD_BOUND = 0.5


def shapely_distance(poses, half_lengths) -> float:
    """Segment distance of two bars by shapely (the outside oracle)."""
    lines = []
    for (x, y, theta), h in zip(poses, half_lengths):
        u = h * np.array([np.cos(theta), np.sin(theta)])
        lines.append(shapely.LineString([(x - u[0], y - u[1]), (x + u[0], y + u[1])]))
    return float(lines[0].distance(lines[1]))


def check(run, what: str, bound: float = BOUND) -> None:
    assert run.finite, f"{what}: NaN or inf in rewards or state"
    assert run.min_distance > 0.0, f"{what}: the bars crossed"
    assert run.worst < bound, f"{what}: penetration {run.worst:.3f} of the thickness, bound {bound}"
    if run.worst > 0:  # the measure itself agrees with shapely at the deepest moment
        d = shapely_distance(run.worst_poses, run.worst_half_lengths)
        assert 2 * CFG.bar_radius - d == pytest.approx(run.worst * 2 * CFG.bar_radius, abs=1e-9)


# ------------------------------------------------------------------ no crossing, bounded depth
STRONGEST = largest_accepted()
STRONGEST_FAST = largest_accepted(**fastest())
STRONGEST_UNICYCLE = {k: v for k, v in largest_accepted(embodiment="unicycle").items() if k != "embodiment"}
STRONGEST_UNICYCLE_FAST = {k: v for k, v in largest_accepted(**fastest("unicycle")).items() if k != "embodiment"}
UNICYCLE_SETTINGS = {"default": {}, "strongest": STRONGEST_UNICYCLE, "strongest_fastest": STRONGEST_UNICYCLE_FAST}


@pytest.mark.parametrize("setting", ["default", "strongest", "strongest_fastest"])
@pytest.mark.parametrize("case", sorted(PAIR_CASES))
def test_two_bars_never_cross(case, setting):
    kwargs = {"default": {}, "strongest": STRONGEST, "strongest_fastest": STRONGEST_FAST}[setting]
    check(pair(case, **kwargs), f"{case} at {setting} {kwargs}")


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("setting", ["default", "strongest", "strongest_fastest"])
def test_ten_bars_crushed_together_never_cross(setting, seed):
    kwargs = {"default": {}, "strongest": STRONGEST, "strongest_fastest": STRONGEST_FAST}[setting]
    check(crush(seed, **kwargs), f"crush seed {seed} at {setting}")


def test_a_hundred_bars_pressed_into_a_crowd_stay_apart():
    """100 bars spawned at 4 times the paper's density (spawn_size 9.5 m), all at full speed towards
    their centroid, turning at +1 and -1: a crowd 23 layers deep. With pymunk's 10 solver iterations
    this reached 0.73 of the thickness in 180 steps; the iterations grown from the crowd's depth
    (``contact_iterations``: 42) keep it below half (0.35). One observed neighbour keeps it cheap
    (the observation does not act on the physics)."""
    kwargs = {"spawn_size": 9.5, "observed_neighbors": 1}
    assert make_config(**{**sized_kwargs(100), **kwargs}).contact_iterations == 42
    check(crowd(100, seed=0, steps=180, **kwargs), "crowd of 100 at 4x density", CROWD_BOUND)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("n_bars", [100, 300])
def test_crowds_at_the_paper_density_stay_apart(n_bars, seed):
    """The issue's drive: sized_kwargs(N), 400 steps. With 10 iterations N = 100 crossed (seed 0) and
    N = 300 crossed (seed 0); now below half the thickness."""
    check(crowd(n_bars, seed=seed, steps=400, observed_neighbors=1), f"crowd of {n_bars}, seed {seed}", CROWD_BOUND)


def test_solver_iterations_grow_with_the_crowd_only_beyond_ten_bars():
    """Small swarms keep pymunk's 10 iterations (the recorded trajectories replay bit for bit);
    deeper crowds get 2 more per layer of bars (hand-computed from crowd_layers)."""
    for n in (2, 4, 6, 10):
        assert make_config(n_bars=n).contact_iterations == 10
    cfg = make_config(**sized_kwargs(300))
    layers = np.sqrt(300 * cfg.half_length / (np.pi * cfg.bar_radius))
    assert cfg.crowd_layers == pytest.approx(layers)
    assert cfg.contact_iterations == 10 + int(np.ceil(2.0 * (layers - 7.5))) == 75
    env = barswarm_v0.parallel_env(**sized_kwargs(300))
    env.reset(seed=0)
    assert env.unwrapped._world.space.iterations == 75


#: 50 substeps with bars at the fastest speed, strongest force and weakest torque the config accepts.
FAST = fast_accepted(50)


def test_the_issues_fast_settings_are_refused():
    """substeps=50, max_speed=10.25, max_force=4000 crossed bars in a pile; now refused, naming the
    rule. FAST sits on both bounds: 0.1 % past either is refused."""
    with pytest.raises(ValueError, match=r"^max_speed=10.25, dt=0.05, substeps=50 are invalid together: .*"
                       r"max_step_translation \* bar_radius = 0.36 \* 0.02"):
        make_config(substeps=50, max_speed=10.25, max_force=4000.0)
    with pytest.raises(ValueError, match=r"^max_torque=5.0 is invalid with max_force=4000.0: .*torque_hold"):
        make_config(substeps=50, max_speed=FAST["max_speed"], max_force=4000.0)
    assert FAST["max_force"] == pytest.approx(4000.0) and FAST["max_torque"] == pytest.approx(665.0)
    make_config(**FAST)
    with pytest.raises(ValueError, match="max_step_translation"):
        make_config(**{**FAST, "max_speed": FAST["max_speed"] * 1.001})
    with pytest.raises(ValueError, match="torque_hold"):
        make_config(**{**FAST, "max_torque": FAST["max_torque"] * 0.999})


@pytest.mark.parametrize("seed", [0, 1])
def test_fastest_accepted_pile_at_fifty_substeps_stays_apart(seed):
    """Ten bars at FAST driven into a pile, depth read after every physics step."""
    check(crush(seed, steps=120, physics_steps=True, **FAST), f"crush seed {seed} at {FAST}", CROWD_BOUND)


@pytest.mark.parametrize("trunk_radius", [0.02, 0.005])
def test_fastest_accepted_bars_piled_onto_a_trunk(trunk_radius):
    """Ten bars at FAST driven onto one orchard trunk (0.005 m: a trunk centre crossed a bar's axis 7
    times before). No bar sinks half its thickness into the trunk, and bars stay within BOUND."""
    run = trunk_pile(1, trunk_radius=trunk_radius, **FAST)
    check(run.bars, f"bars on a {trunk_radius} m trunk", BOUND)
    assert run.worst_sink < 0.5, f"a bar sank {run.worst_sink:.3f} of its thickness into a trunk"
    assert run.min_centre_distance > trunk_radius


@pytest.mark.parametrize("setting", sorted(UNICYCLE_SETTINGS))
@pytest.mark.parametrize("case", sorted(UNICYCLE_PAIR_CASES))
def test_two_unicycle_bars_never_cross(case, setting):
    kwargs = UNICYCLE_SETTINGS[setting]
    check(pair(case, unicycle=True, **kwargs), f"unicycle {case} at {setting}")


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("setting", sorted(UNICYCLE_SETTINGS))
def test_ten_unicycle_bars_crushed_together_never_cross(setting, seed):
    kwargs = UNICYCLE_SETTINGS[setting]
    check(crush(seed, unicycle=True, **kwargs), f"unicycle crush seed {seed} at {setting}")


def test_largest_accepted_really_is_the_largest():
    """The strongest settings above sit on the bound: one percent more force is refused, naming
    the field; torques are accepted up to the largest float (the drives above use it)."""
    for kwargs in (STRONGEST, {**STRONGEST_UNICYCLE, "embodiment": "unicycle"}):
        cfg = make_config(**kwargs)
        force, torque = (
            ("robot_max_force", "robot_max_torque") if cfg.embodiment == "unicycle" else ("max_force", "max_torque")
        )
        assert set(cfg.actuator_pushes()) == {force, torque}
        for name in (force,):
            assert cfg.actuator_pushes()[name] == pytest.approx(cfg.actuator_push, rel=1e-9)
            with pytest.raises(ValueError, match=rf"^{name}=.*actuator_push=0.2"):
                make_config(**{**kwargs, name: getattr(cfg, name) * 1.01})
        assert getattr(cfg, torque) == np.finfo(float).max


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_bars": 2, "max_force": 1e4, "max_torque": 1e4},
        {"max_force": 1000.0},
        {"embodiment": "unicycle", "robot_max_force": 1e4},
    ],
    ids=["two_bars_1e4", "ten_bars_1000", "unicycle_force_1e4"],
)
def test_actuators_that_pass_bars_through_each_other_are_refused(kwargs):
    """The settings that crossed bars before (NaN rewards, J = inf) are refused at construction."""
    name = next(k for k in kwargs if k.endswith("max_force"))
    with pytest.raises(ValueError, match=rf"^{name}=.*would push bars through each other"):
        barswarm_v0.parallel_env(**kwargs)


def test_contact_solver_is_set_from_the_bar_thickness():
    """pymunk's default slop (0.1 m) is more than a bar's whole thickness (0.04 m)."""
    env = barswarm_v0.parallel_env()
    env.reset(seed=0)  # every reset builds the world
    space = env.unwrapped._world.space
    assert space.collision_slop == pytest.approx(CFG.contact_slop * CFG.bar_radius)
    assert space.collision_slop < 0.1 * 2 * CFG.bar_radius
    # the overlap beyond the slop shrinks by contact_correction every physics step
    assert 1 - space.collision_bias**CFG.physics_dt == pytest.approx(CFG.contact_correction)
    uni = barswarm_v0.parallel_env(embodiment="unicycle", robot_radius=0.019).unwrapped
    uni.reset(seed=0)
    assert uni._world.space.collision_slop == pytest.approx(CFG.contact_slop * 0.019)


# ------------------------------------------------------------------ masses
@pytest.mark.parametrize("name", ["bar_mass", "robot_mass"])
@pytest.mark.parametrize("value", [1e200, 1e-310, 1e7, 1e-7])
def test_masses_that_overflow_the_solver_are_refused(name, value):
    with pytest.raises(
        ValueError,
        match=rf"^{name}={re.escape(repr(value))} is invalid: must be >= 1e-06 and <= 1000000.0 \(outside, pymunk",
    ):
        make_config(embodiment="unicycle", **{name: value})


@pytest.mark.parametrize(
    "kwargs",
    [
        {"bar_mass": 1e6, "max_force": 2e7, "max_torque": 5e6},
        {"bar_mass": 1e-6, "max_force": 2e-5, "max_torque": 1e-5},
        {"embodiment": "unicycle", "bar_mass": 1e6, "robot_mass": 1e6, "robot_max_force": 2e7, "robot_max_torque": 2e6},
        {
            "embodiment": "unicycle",
            "bar_mass": 1e-6,
            "robot_mass": 1e-6,
            "robot_max_force": 2e-5,
            "robot_max_torque": 1e-6,
        },
    ],
    ids=["bar_heavy", "bar_light", "unicycle_heavy", "unicycle_light"],
)
def test_masses_at_the_ends_of_the_range_simulate(kwargs):
    env = barswarm_v0.parallel_env(**kwargs).unwrapped
    env.reset(seed=0)
    start = env.poses
    rng = np.random.default_rng(0)
    for _ in range(60):
        _, reward, _, _ = env.step_array(rng.uniform(-1, 1, (env.config.n_bars, env._action_size)))
        assert np.isfinite(reward).all() and np.isfinite(env._world.state()).all()
    assert np.abs(env.poses[:, :2] - start[:, :2]).max() > 0.05  # the bars did move


# ------------------------------------------------------------------ start validation == contact
R = CFG.bar_radius
H = CFG.half_length
#: (name, pose of bar 1 given bar 0 at (x0, y0, 0) and their segment distance g)
GEOMETRIES = {
    "parallel": lambda x0, y0, g: (x0, y0 + g, 0.0),
    "tee": lambda x0, y0, g: (x0, y0 + g + H, np.pi / 2),
    "end_to_end": lambda x0, y0, g: (x0 + 2 * H + g, y0, 0.0),
}


def start(x0, y0, geometry, gap):
    poses = np.array([(x0, y0, 0.0), GEOMETRIES[geometry](x0, y0, gap)])
    return poses, float(bar_distance(poses[0], poses[1], H, H))


def zero_steps(env, steps):
    new = 0
    for _ in range(steps):
        *_, infos = env.step({a: np.zeros(3, np.float32) for a in env.agents})
        new += sum(i["new_contacts"] for i in infos.values())
    return new


@pytest.mark.parametrize("where", ["origin", "far"])
@pytest.mark.parametrize("geometry", sorted(GEOMETRIES))
def test_start_validation_and_contact_detection_agree(geometry, where):
    """Accepted start gaps never count as a contact; refused ones are those the physics may touch at."""
    x0 = y0 = 0.0 if where == "origin" else 0.7 * CFG.max_position
    env = barswarm_v0.parallel_env(n_bars=2)
    clearance = 2 * R + CFG.start_margin
    # refused: exactly touching, and inside the margin; the message says why
    for gap in (2 * R, 2 * R + 1e-9 * CFG.start_margin, 2 * R + 0.5 * CFG.start_margin):
        poses, d = start(x0, y0, geometry, gap)
        assert d < clearance
        with pytest.raises(ValueError, match=r"overlap or touch .*start_margin.*counts a contact"):
            env.reset(options={"poses": poses})
    # accepted just outside the margin: no contact, now or after the bars settle
    poses, d = start(x0, y0, geometry, 2 * R + 2 * CFG.start_margin)
    assert d >= clearance
    if where == "origin":
        assert shapely_distance(poses, (H, H)) == pytest.approx(d, abs=1e-15)
    env.reset(options={"poses": poses})
    assert zero_steps(env, 1) == 0 and not env.unwrapped.touching.any()
    assert zero_steps(env, 20) == 0 and env.unwrapped.swarm_metrics()["collisions"] == 0


def test_physics_counts_contact_from_twice_the_radius():
    """The other side of the boundary (poses placed past validation): side by side at 2 r counts."""
    for gap, touching in ((2 * R, True), (2 * R - 1e-12, True), (2 * R + 1e-12, False)):
        world = make_world(barswarm_v0.parallel_env(n_bars=2).unwrapped.config)  # fresh: no contact cached
        world.set_poses(np.array([(0.0, 0.0, 0.0), (0.0, gap, 0.0)]))
        world.command_buffer[:] = 0.0
        world.advance()
        assert bool(world.touching) is touching, gap


# ------------------------------------------------------------------ pose bounds
@pytest.mark.parametrize(
    "row, column, value, match",
    [
        (1, 0, 1e15, r"\[1, 0\] = 1000000000000000.0 is invalid: \|x\| and \|y\| must be at most"),
        (0, 1, -1e15, r"\[0, 1\] = -1000000000000000.0 is invalid: .*max_position = 70368.7 m"),
        (1, 2, 1e17, r"\[1, 2\] = 1e\+17 is invalid: \|theta\| must be at most .*= 211635 rad"),
    ],
)
def test_poses_float64_cannot_simulate_are_refused(row, column, value, match):
    env = barswarm_v0.parallel_env(n_bars=2)
    poses = np.array([(0.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
    poses[row, column] = value
    with pytest.raises(ValueError, match=match):
        env.reset(options={"poses": poses})


def test_bars_at_the_position_bound_move_as_at_the_origin():
    """Translation invariance as oracle: far out, a step moves a bar as it does at the origin."""
    bound = CFG.max_position
    rel = np.array([(0.0, 0.0, 0.3), (0.0, 1.0, -0.2)])
    act = {"bar_0": np.array([1.0, 0.3, 1.0], np.float32), "bar_1": np.array([-0.2, 1.0, -1.0], np.float32)}
    moves = []
    for offset in (0.0, 0.99 * bound):
        env = barswarm_v0.parallel_env(n_bars=2)
        start_poses = rel + (offset, -offset, 0.0)
        env.reset(options={"poses": start_poses})
        for _ in range(5):
            env.step(act)
        moves.append(env.unwrapped._world.state()[:, :3] - start_poses)
    assert np.abs(moves[0][:, :2]).max() > 0.05  # they did move
    np.testing.assert_allclose(moves[1], moves[0], atol=1e-6)
    env.reset(options={"poses": rel + (bound - 1.0, bound - 1.0, 0.0)})  # inside the bound: accepted
