"""Embodiment plug-ins: the registry, a test-only body run through PettingZoo's API test, and the seams.

``tests/support/world_frame_bar.py`` is a whole new embodiment (a bar whose action is a
world-frame velocity); registering it is one line. Its trajectory under the expert must
match the bar embodiment's (the same law, the same bars, only the action's frame differs).
"""

from __future__ import annotations

import ast
import math
import pathlib
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from barswarm_env import barswarm_v0, embodiments, make_config
from barswarm_env.physics import make_world
from baselines import adapter_registry
from baselines.swarm_law import SwarmLawPolicy
from tests.support import world_frame_bar
from tests.support.optional import require

ROOT = pathlib.Path(__file__).resolve().parents[2]
KW = {"n_bars": 4, "spawn_size": 3.0}


@pytest.fixture
def world_frame():
    embodiments.register(world_frame_bar.NAME, "tests.support.world_frame_bar")  # the body's registry line
    adapter_registry.register_adapter(world_frame_bar.NAME, "tests.support.world_frame_bar:WorldFrameExpert")  # expert
    yield world_frame_bar.NAME
    embodiments.unregister(world_frame_bar.NAME)
    adapter_registry.unregister_adapter(world_frame_bar.NAME)


def test_registry_lists_bar_and_unicycle_and_config_choices_follow_it(world_frame):
    assert tuple(embodiments.NAMES)[:2] == ("bar", "unicycle")
    assert make_config(embodiment=world_frame).embodiment == world_frame
    embodiments.unregister(world_frame)
    refused = r"embodiment='world_frame_bar' is invalid: must be one of \('bar', 'unicycle'\)"
    with pytest.raises(ValueError, match=refused):
        make_config(embodiment=world_frame)


def test_register_refuses_bad_names_and_duplicates():
    with pytest.raises(ValueError, match="already registered"):
        embodiments.register("bar", "tests.support.world_frame_bar")
    with pytest.raises(ValueError, match="identifier"):
        embodiments.register("no good", "tests.support.world_frame_bar")
    with pytest.raises(ValueError, match="has name"):
        embodiments.register("other", world_frame_bar.EMBODIMENT)


def test_test_only_embodiment_passes_the_parallel_api_test(world_frame):
    env = barswarm_v0.parallel_env(embodiment=world_frame, **KW)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(env, num_cycles=30)
    base = env.unwrapped
    base.reset(seed=1)
    assert env.action_space("bar_0").shape == (3,)
    assert base.obs_layout.own_size == 6 and base.obs_layout.heading == slice(4, 6)
    assert base.headings.shape == (4,) and "mean_heading" in base.swarm_metrics()
    with pytest.raises(AttributeError, match="embodiment='world_frame_bar'"):
        _ = barswarm_v0.parallel_env(**KW).unwrapped.headings


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_world_frame_expert_moves_the_swarm_as_the_bar_expert_does(world_frame, monkeypatch, backend):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    poses = []
    for embodiment in ("bar", world_frame):
        env = barswarm_v0.parallel_env(embodiment=embodiment, **KW)
        policy = SwarmLawPolicy(env)
        obs, _ = env.reset(seed=3)
        obs_sin_cos = obs["bar_0"][env.unwrapped.obs_layout.own_size :]  # neighbour slots after the own block
        for _ in range(25):
            obs, *_ = env.step(policy(obs))
        poses.append((env.unwrapped.poses, obs_sin_cos, env.unwrapped.swarm_metrics()["lyapunov"]))
    (bar_poses, bar_slots, bar_j), (wf_poses, wf_slots, wf_j) = poses
    np.testing.assert_array_equal(bar_slots, wf_slots)  # the neighbour block moved intact behind the own block
    np.testing.assert_allclose(wf_poses, bar_poses, atol=1e-6)
    assert wf_j == pytest.approx(bar_j, rel=1e-6)


def test_world_frame_observations_are_its_headings(world_frame):
    env = barswarm_v0.parallel_env(embodiment=world_frame, **KW)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    got = np.stack([obs[a][base.obs_layout.heading] for a in env.agents])
    np.testing.assert_allclose(got, np.column_stack((np.sin(base.body_angles), np.cos(base.body_angles))), atol=1e-7)


# ------------------------------------------------------------------ seams
def _sources(*dirs):
    for d in dirs:
        yield from sorted((ROOT / d).rglob("*.py"))


def test_no_string_branch_on_an_embodiment_outside_the_embodiment_modules():
    names = {"bar", "unicycle"}
    offenders = []
    for path in _sources("barswarm_env", "baselines", "training"):
        if "embodiments" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Compare):
                consts = [c.value for c in [node.left, *node.comparators] if isinstance(c, ast.Constant)]
                if names & {c for c in consts if isinstance(c, str)}:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, f"embodiment string branches outside barswarm_env/embodiments: {offenders}"


def _imports(path):
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            found.add((node.module or "", tuple(a.name for a in node.names)))
        elif isinstance(node, ast.Import):
            found.update((a.name, ()) for a in node.names)
    return found


def test_physics_and_unicycle_world_do_not_import_each_other_or_private_names():
    physics = _imports(ROOT / "barswarm_env" / "physics.py")
    assert not [m for m, _ in physics if "unicycle" in m]
    for module, names in _imports(ROOT / "barswarm_env" / "embodiments" / "unicycle" / "world.py"):
        assert not [n for n in names if n.startswith("_")], (module, names)


def test_config_lists_embodiments_without_importing_them():
    import subprocess
    import sys

    code = (
        "import sys; import barswarm_env.embodiments as e; import barswarm_env.config; "
        "print(tuple(e.NAMES), 'barswarm_env.embodiments.unicycle.embodiment' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split("(", 1)[1].strip() == "'bar', 'unicycle') False"


# ------------------------------------------------------------ config fields
def test_frictions_come_from_the_config():
    world = make_world(make_config(n_bars=2, bar_friction=0.25))
    assert {s.friction for s in world.space.shapes} == {0.25}
    world = make_world(make_config(n_bars=2, embodiment="unicycle", bar_friction=0.25, robot_friction=0.125))
    assert {s.friction for s in world.space.shapes} == {0.25, 0.125}


def test_robot_start_heading_comes_from_the_config():
    env = barswarm_v0.parallel_env(embodiment="unicycle", robot_start_heading=0.25, **KW)
    obs, _ = env.reset(seed=0)
    heading = obs["bar_0"][env.unwrapped.obs_layout.robot_heading]
    np.testing.assert_allclose(heading, [math.sin(0.25), math.cos(0.25)] * 2, atol=1e-6)


@pytest.mark.parametrize(
    "field, value", [("bar_friction", -0.1), ("robot_friction", float("nan")), ("robot_start_heading", 4.0)]
)
def test_new_config_fields_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        make_config(**{field: value})


# ------------------------------------------------------------------- render
def test_robots_are_drawn_at_the_configured_radius():
    require("pygame")
    from barswarm_env.render import ROBOT_COLOUR, SwarmRenderer

    renderer = SwarmRenderer("rgb_array", 600, 6.0, 20)  # 100 px per metre
    poses = np.array([[0.0, 1.0, 0.0]])
    robots = np.array([[-1.0, -1.0, 0.0]])
    for radius in (0.05, 0.1):
        frame = renderer.render(poses, [0.3], 0.02, np.zeros((0, 2), int), [False], robots, robot_radius=radius)
        area = np.all(frame == ROBOT_COLOUR, axis=-1).sum()
        assert area == pytest.approx(math.pi * (100 * radius) ** 2, rel=0.2), radius


def test_kernels_place_observations_by_the_layout_of_any_body(world_frame, monkeypatch):
    """A body with a 6-wide own block: the compiled backend's observations equal the numpy reference's."""
    obs = {}
    for backend in ("numba", "numpy"):
        monkeypatch.setenv("BARSWARM_BACKEND", backend)
        env = barswarm_v0.parallel_env(embodiment=world_frame, **KW)
        env.reset(seed=5)
        rng = np.random.default_rng(0)
        for _ in range(5):
            out, *_ = env.step({a: rng.uniform(-1, 1, 3) for a in env.agents})
        obs[backend] = np.stack([out[a] for a in env.possible_agents])
    np.testing.assert_allclose(obs["numba"], obs["numpy"], atol=1e-6)


# ---------------------------------------------------------------- consensus
def test_consensus_modes_have_one_registry():
    from barswarm_env import consensus, kernels
    from barswarm_env.config import CONSENSUS_MODES
    from barswarm_env.metrics import consensus_potential

    assert tuple(CONSENSUS_MODES) == consensus.NAMES == tuple(kernels.CONSENSUS_CODES)
    x = np.linspace(-3.0, 3.0, 13)
    phi = getattr(kernels._phi, "py_func", kernels._phi)
    for name, mode in consensus.MODES.items():
        compiled = [kernels._phi(v, 0.7, kernels.CONSENSUS_CODES[name]) for v in x]
        np.testing.assert_allclose(compiled, consensus_potential(x, 0.7, name), atol=1e-15)
        np.testing.assert_allclose([phi(v, 0.7, mode.code) for v in x], compiled, atol=1e-15)
    with pytest.raises(ValueError, match=r"consensus='polar' is invalid: must be one of \('paper', 'nematic'"):
        consensus_potential(x, 1.0, "polar")
