"""Pygame-ce renderer for the barswarm environment.

Draws bar-shaped robots (thick rounded segments), the interaction-graph edges
between them and, optionally, the two end robots of every bar, either into a
window (``"human"``) or into an off-screen RGB array (``"rgb_array"``).
pygame is imported lazily, so the rest of the package works without it.

Several human renderers can be open at once: each has its own ``pygame.Window``
(pygame-ce >= 2.4; tested with 2.5.8), and ``pygame.display``, which is process-wide, is
reference-counted (``_DISPLAY``, the renderers with an open window): it is initialised with the first window and
quit only when the last one closes, and only if this module initialised it.
A window whose display was quit by other code is reopened at the next frame.
"""

from __future__ import annotations

import os
import weakref

import numpy as np
from gymnasium.error import DependencyNotInstalled

RENDER_MODES = ("human", "rgb_array")

# Colours (RGB).
BACKGROUND_COLOUR = (255, 255, 255)
EDGE_COLOUR = (200, 200, 200)
BAR_COLOUR = (50, 90, 200)
TOUCHING_BAR_COLOUR = (220, 40, 40)
MIDPOINT_COLOUR = (20, 20, 20)
END_B_COLOUR = (255, 210, 0)
ROBOT_COLOUR = (30, 150, 70)
ROBOT_HEADING_COLOUR = (0, 0, 0)
SCALE_BAR_COLOUR = (0, 0, 0)
STATIC_BODY_COLOUR = (120, 85, 50)  # a scenario's walls and trunks

# Sizes: world sizes in metres, screen sizes in pixels (a robot's radius is its config's robot_radius).
MIN_ROBOT_RADIUS_PX = 3
ROBOT_HEADING_LENGTH = 2.0  # heading line length, in robot radii
MIN_BAR_WIDTH_PX = 2
MIDPOINT_DOT_RADIUS_PX = 2
END_B_MARKER_FRACTION = 0.6  # end-B marker radius, as a fraction of the bar radius
END_B_MARKER_POSITION = 0.75  # marker sits this far from the midpoint toward B (in half lengths)
MIN_END_B_MARKER_PX = 1
EDGE_WIDTH_PX = 1
LINE_WIDTH_PX = 2
FIT_FRACTION = 0.9  # zoom out when the swarm spans more than this fraction of the view
SCALE_BAR_LENGTH_M = 1.0
SCALE_BAR_LABEL = "1 m"
SCALE_BAR_MARGIN_PX = 10
SCALE_BAR_TICK_PX = 4
FONT_SIZE_PX = 18

PYGAME_MISSING = 'pygame-ce is not installed; run pip install "barswarm[render]"'
WINDOW_TITLE = "barswarm"


class _DisplayUsers:
    """Renderers with an open human window, and whether this module initialised pygame.display.

    A weak set, so that a renderer dropped without ``close()`` does not keep the display up for ever.
    """

    def __init__(self) -> None:
        self.renderers: weakref.WeakSet = weakref.WeakSet()
        self.initialised_here = False

    def acquire(self, pg, renderer) -> None:
        if not pg.display.get_init():
            pg.display.init()
            self.initialised_here = True
        self.renderers.add(renderer)

    def release(self, pg, renderer) -> None:
        self.renderers.discard(renderer)
        if not self.renderers and self.initialised_here:
            if pg.display.get_init():
                pg.display.quit()
            self.initialised_here = False


_DISPLAY = _DisplayUsers()


class SwarmRenderer:
    """Renders a swarm of bars centred on the centroid of their midpoints."""

    def __init__(self, render_mode: str, window_size: int, view_size: float, fps: int):
        if render_mode not in RENDER_MODES:
            raise ValueError(f"Unsupported render_mode {render_mode!r}; expected one of {RENDER_MODES}")
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:
            raise DependencyNotInstalled(PYGAME_MISSING) from exc
        self._pg = pygame
        self.render_mode = render_mode
        self.window_size = int(window_size)
        self.view_size = float(view_size)
        self.fps = int(fps)
        self._canvas = pygame.Surface((self.window_size, self.window_size))
        self._window = None
        self._clock = None
        self._font = None
        self._font_failed = False

    def render(
        self, poses, half_lengths, bar_radius, edges, touching, robots=None, robot_radius=None, extras=None, centre=None
    ) -> np.ndarray | None:
        """Draw one frame; return an (H, W, 3) uint8 array in rgb_array mode, else None.

        ``robots`` (optional): (..., 3) axle poses (x, y, heading) of robots drawn as discs of
        ``robot_radius`` m (required with ``robots``) with a heading line.
        ``extras(pygame, canvas, to_px)``, if given, draws a scenario's items (static bodies)
        under the bars; ``to_px`` maps world points (M, 2) to pixels and has a ``scale`` (px/m).
        ``centre`` (2,), if given, fixes the view's centre (a scenario's, e.g. the orchard's
        middle); by default the view follows the centroid of the midpoints.
        """
        pg = self._pg
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        half = np.asarray(half_lengths, dtype=float).reshape(-1)
        edges = np.asarray(edges, dtype=int).reshape(-1, 2)
        touching = np.asarray(touching, dtype=bool).reshape(-1)
        bar_radius = float(bar_radius)

        mids = poses[:, :2]
        axis = np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1)
        ends_a = mids - half[:, None] * axis
        ends_b = mids + half[:, None] * axis
        to_px = self._make_transform(mids, ends_a, ends_b, bar_radius, centre)
        scale = to_px.scale

        # One vectorised transform for every point we need.
        normal = np.stack([-axis[:, 1], axis[:, 0]], axis=1)
        half_width_m = max(bar_radius, MIN_BAR_WIDTH_PX / (2.0 * scale))
        offset = half_width_m * normal
        corners = np.stack([ends_a + offset, ends_b + offset, ends_b - offset, ends_a - offset], axis=1)
        markers = mids + END_B_MARKER_POSITION * half[:, None] * axis
        pts = to_px(np.concatenate([mids, ends_a, ends_b, markers, corners.reshape(-1, 2)]))
        n = len(mids)
        mid_px, a_px, b_px = pts[:n], pts[n : 2 * n], pts[2 * n : 3 * n]
        marker_centre_px = pts[3 * n : 4 * n]
        corner_px = pts[4 * n :].reshape(n, 4, 2)
        cap_px = max(half_width_m * scale, MIN_BAR_WIDTH_PX / 2.0)
        marker_px = max(END_B_MARKER_FRACTION * cap_px, MIN_END_B_MARKER_PX)

        canvas = self._canvas
        canvas.fill(BACKGROUND_COLOUR)
        if extras is not None:  # scenario plug-in: static bodies under the swarm
            extras(pg, canvas, to_px)
        for i, j in edges:
            pg.draw.line(canvas, EDGE_COLOUR, mid_px[i], mid_px[j], EDGE_WIDTH_PX)
        for k in range(n):
            colour = TOUCHING_BAR_COLOUR if k < len(touching) and touching[k] else BAR_COLOUR
            pg.draw.polygon(canvas, colour, corner_px[k])
            pg.draw.circle(canvas, colour, a_px[k], cap_px)
            pg.draw.circle(canvas, colour, b_px[k], cap_px)
            pg.draw.circle(canvas, MIDPOINT_COLOUR, mid_px[k], MIDPOINT_DOT_RADIUS_PX)
            pg.draw.circle(canvas, END_B_COLOUR, marker_centre_px[k], marker_px)
        if robots is not None:
            if robot_radius is None:
                raise ValueError("render(robots=...) needs robot_radius (m): the robots' disc radius")
            self._draw_robots(canvas, np.asarray(robots, dtype=float).reshape(-1, 3), float(robot_radius), to_px)
        self._draw_scale_bar(canvas, scale)

        if self.render_mode == "rgb_array":
            return np.ascontiguousarray(np.transpose(pg.surfarray.array3d(canvas), (1, 0, 2)), dtype=np.uint8)
        self._show(canvas)
        return None

    def close(self) -> None:
        """Close this renderer's window if one was opened (other renderers' stay open); safe to call repeatedly."""
        if self._window is not None:
            if self._pg.display.get_init():
                self._window.destroy()
            self._window = None
            self._clock = None
            _DISPLAY.release(self._pg, self)

    # -- helpers -----------------------------------------------------------

    def _make_transform(self, mids, ends_a, ends_b, bar_radius, centre=None):
        """Return a world->pixel function (with a ``scale`` attribute, px per metre)."""
        if centre is not None:
            centre = np.asarray(centre, dtype=float).reshape(2)
        else:
            centre = mids.mean(axis=0) if len(mids) else np.zeros(2)
        view = self.view_size
        if len(mids):
            # Extent measured about the centroid, so the whole swarm fits the centred view.
            ends = np.concatenate([ends_a, ends_b])
            span = 2.0 * (np.abs(ends - centre).max() + bar_radius)
            view = max(view, span / FIT_FRACTION)
        scale = self.window_size / view
        half_window = self.window_size / 2.0

        def to_px(points):
            rel = (np.asarray(points, dtype=float) - centre) * scale
            return np.column_stack([half_window + rel[:, 0], half_window - rel[:, 1]])

        to_px.scale = scale
        return to_px

    def _draw_robots(self, canvas, robots, robot_radius, to_px):
        pg = self._pg
        radius = max(robot_radius * to_px.scale, MIN_ROBOT_RADIUS_PX)
        centres = to_px(robots[:, :2])
        length = ROBOT_HEADING_LENGTH * radius
        tips = centres + length * np.column_stack([np.cos(robots[:, 2]), -np.sin(robots[:, 2])])
        for centre, tip in zip(centres, tips, strict=True):
            pg.draw.circle(canvas, ROBOT_COLOUR, centre, radius)
            pg.draw.line(canvas, ROBOT_HEADING_COLOUR, centre, tip, LINE_WIDTH_PX)

    def _draw_scale_bar(self, canvas, scale):
        pg = self._pg
        left = SCALE_BAR_MARGIN_PX
        right = left + SCALE_BAR_LENGTH_M * scale
        y = self.window_size - SCALE_BAR_MARGIN_PX
        pg.draw.line(canvas, SCALE_BAR_COLOUR, (left, y), (right, y), LINE_WIDTH_PX)
        for x in (left, right):
            pg.draw.line(canvas, SCALE_BAR_COLOUR, (x, y - SCALE_BAR_TICK_PX), (x, y), LINE_WIDTH_PX)
        font = self._get_font()
        if font is not None:
            label = font.render(SCALE_BAR_LABEL, True, SCALE_BAR_COLOUR)
            canvas.blit(label, (left, y - SCALE_BAR_TICK_PX - label.get_height()))

    def _get_font(self):
        """Return a font for labels, or None if fonts are unavailable."""
        if self._font is not None and not self._pg.font.get_init():  # other code quit pygame.font
            self._font = None
        if self._font is None and not self._font_failed:
            try:
                self._pg.font.init()
                self._font = self._pg.font.Font(None, FONT_SIZE_PX)
            except (ImportError, NotImplementedError, OSError, RuntimeError, self._pg.error):
                self._font_failed = True
        return self._font

    def _show(self, canvas):
        pg = self._pg
        if self._window is not None and not pg.display.get_init():  # quit by other code: reopen
            self._window = None
            _DISPLAY.release(pg, self)
        if self._window is None:
            self._open_window()
        pg.event.pump()
        self._window.get_surface().blit(canvas, (0, 0))
        self._window.flip()
        self._clock.tick(self.fps)

    def _open_window(self) -> None:
        """Open this renderer's window now (human mode; the first frame would otherwise open it)."""
        if self.render_mode != "human" or self._window is not None:
            return
        pg = self._pg
        _DISPLAY.acquire(pg, self)
        try:
            self._window = pg.Window(WINDOW_TITLE, (self.window_size, self.window_size))
        except BaseException:
            _DISPLAY.release(pg, self)
            raise
        self._clock = pg.time.Clock()


def draw_static_bodies(pg, canvas, to_px, statics) -> None:
    """Draw a scenario's static capsules (``scenarios.StaticBodies``) to scale: discs and thick segments."""
    if not len(statics):
        return
    a_px, b_px = to_px(statics.a), to_px(statics.b)
    radius_px = np.maximum(statics.radius * to_px.scale, MIN_BAR_WIDTH_PX / 2.0)
    for a, b, r in zip(a_px, b_px, radius_px, strict=True):
        pg.draw.circle(canvas, STATIC_BODY_COLOUR, a, r)
        if not np.array_equal(a, b):
            pg.draw.circle(canvas, STATIC_BODY_COLOUR, b, r)
            pg.draw.line(canvas, STATIC_BODY_COLOUR, a, b, max(int(round(2.0 * r)), 1))
