"""Tests for barswarm_env.render.SwarmRenderer (off-screen and dummy-window)."""

import importlib.util
import pathlib

import numpy as np
import pytest

from tests.support.optional import require

require("pygame")

try:
    from barswarm_env.render import SwarmRenderer
except ImportError:  # package __init__ may import modules that are not available
    _PATH = pathlib.Path(__file__).resolve().parents[2] / "barswarm_env" / "render.py"
    _SPEC = importlib.util.spec_from_file_location("barswarm_render", _PATH)
    _MODULE = importlib.util.module_from_spec(_SPEC)
    _SPEC.loader.exec_module(_MODULE)
    SwarmRenderer = _MODULE.SwarmRenderer

SIZE = 200
VIEW = 4.0  # metres; 50 px per metre
CENTRE = SIZE // 2
WHITE = np.array([255, 255, 255])
RADIUS = 0.05
NO_EDGES = np.zeros((0, 2), dtype=int)


#: Disc radius of the robots drawn by ``draw`` (m): the config's default.
ROBOT_RADIUS = 0.02


def draw(poses, half_lengths=None, edges=NO_EDGES, touching=None, robots=None):
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    half_lengths = np.full(n, 0.5) if half_lengths is None else half_lengths
    touching = np.zeros(n, dtype=bool) if touching is None else touching
    renderer = SwarmRenderer("rgb_array", SIZE, VIEW, 30)
    try:
        robot_radius = None if robots is None else ROBOT_RADIUS
        return renderer.render(poses, half_lengths, RADIUS, edges, touching, robots, robot_radius)
    finally:
        renderer.close()


def is_white(pixel):
    return bool(np.all(pixel == WHITE))


def test_rgb_array_shape_dtype_and_content():
    img = draw([[0.0, 0.0, 0.3], [1.0, 0.5, 1.0]])
    assert img.shape == (SIZE, SIZE, 3)
    assert img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 1


def test_horizontal_bar_covers_centre_row():
    img = draw([[0.0, 0.0, 0.0]])
    # bar spans +-0.5 m = +-25 px around the centre
    for dx in (-20, -10, 5, 10, 20):
        assert not is_white(img[CENTRE, CENTRE + dx])
    assert is_white(img[CENTRE - 40, CENTRE])
    assert is_white(img[CENTRE + 40, CENTRE])


def test_vertical_bar_covers_centre_column():
    img = draw([[0.0, 0.0, np.pi / 2]])
    for dy in (-20, -10, 5, 10, 20):
        assert not is_white(img[CENTRE + dy, CENTRE])
    assert is_white(img[CENTRE, CENTRE - 40])
    assert is_white(img[CENTRE, CENTRE + 40])


def test_y_axis_points_up():
    # two bars; the higher one (larger y) should appear in the upper rows
    img = draw([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]], half_lengths=np.array([0.5, 0.1]))
    assert not is_white(img[CENTRE - 50, CENTRE + 20])  # long bar at y=+1 m
    assert is_white(img[CENTRE + 50, CENTRE + 20])  # short bar at y=-1 m does not reach


def test_touching_bar_is_red_and_other_is_not():
    poses = [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    img = draw(poses, half_lengths=np.array([0.4, 0.4]), touching=np.array([True, False]))
    touching_px = img[CENTRE, CENTRE - 60].astype(int)  # x = -1.2 m, on bar 0 body
    calm_px = img[CENTRE, CENTRE + 60].astype(int)  # x = +1.2 m, on bar 1 body
    assert touching_px[0] > touching_px[1] + 50 and touching_px[0] > touching_px[2] + 50
    assert not (calm_px[0] > calm_px[1] and calm_px[0] > calm_px[2])


def test_moving_a_bar_changes_image():
    a = draw([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    b = draw([[0.0, 0.0, 0.0], [1.0, 0.7, 0.0]])
    assert not np.array_equal(a, b)


def test_edges_draw_between_distant_bars():
    poses = [[-1.5, 0.0, np.pi / 2], [1.5, 0.0, np.pi / 2]]
    half = np.array([0.3, 0.3])
    with_edge = draw(poses, half_lengths=half, edges=np.array([[0, 1]]))
    without_edge = draw(poses, half_lengths=half, edges=NO_EDGES)
    assert not is_white(with_edge[CENTRE, CENTRE])
    assert is_white(without_edge[CENTRE, CENTRE])


def test_robots_draw_something_extra():
    poses = np.array([[0.0, 0.0, 0.0]])
    robots = np.array([[[-0.5, 0.0, np.pi / 2], [0.5, 0.0, -np.pi / 2]]])
    assert not np.array_equal(draw(poses), draw(poses, robots=robots))


def test_large_swarm_zooms_out_to_fit():
    # bars 8 m apart do not fit a 4 m view; both must still be visible
    img = draw([[-4.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    left, right = img[:, : SIZE // 4], img[:, 3 * SIZE // 4 :]
    assert not np.all(left == 255) and not np.all(right == 255)


def test_empty_swarm_renders():
    img = draw(np.zeros((0, 3)), half_lengths=np.zeros(0))
    assert img.shape == (SIZE, SIZE, 3)


def test_invalid_render_mode_raises():
    with pytest.raises(ValueError, match="bogus"):
        SwarmRenderer("bogus", SIZE, VIEW, 30)


def test_close_twice_and_without_render():
    renderer = SwarmRenderer("rgb_array", SIZE, VIEW, 30)
    renderer.close()
    renderer.close()


def test_human_mode_returns_none(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    renderer = SwarmRenderer("human", SIZE, VIEW, 1000)
    try:
        out = renderer.render(np.array([[0.0, 0.0, 0.0]]), np.array([0.5]), RADIUS, NO_EDGES, np.array([False]))
        assert out is None
    finally:
        renderer.close()
        renderer.close()
