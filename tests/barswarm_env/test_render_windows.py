"""Human rendering with several windows, and the bound on ``render_size``.

pygame runs off-screen (``SDL_VIDEODRIVER=dummy``, set by conftest). Oracles:
``pygame.display.get_init()`` (is the process-wide video system up), each
window's own pixels against the ``rgb_array`` frame of the same state, and
the poses of an env that was never rendered (rendering must not change the
physics).
"""

from __future__ import annotations

import gc

import numpy as np
import pytest

from tests.support.optional import require

pygame = require("pygame")

from barswarm_env import barswarm_v0  # noqa: E402

SMALL = dict(n_bars=3, render_size=96)
STEPS = 3


@pytest.fixture(autouse=True)
def clean_display():
    """Start and end every test with pygame's video system down."""
    pygame.display.quit()
    yield
    pygame.display.quit()


def zero(env):
    return {a: np.zeros(3) for a in env.agents}


def window_pixels(env) -> np.ndarray:
    surface = env.unwrapped._renderer._window.get_surface()
    return np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2))


def frame_of(env) -> np.ndarray:
    """The rgb_array frame of ``env``'s current poses, from an env that renders off-screen."""
    ref = barswarm_v0.parallel_env(render_mode="rgb_array", **SMALL)
    ref.reset(options={"poses": env.poses})
    return ref.render()


def test_closing_one_human_env_leaves_the_other_running():
    a = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    b = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    plain = barswarm_v0.parallel_env(**SMALL)
    for env in (a, b, plain):
        env.reset(seed=0)
        env.step(zero(env))
    a.close()
    assert pygame.display.get_init()  # b's window still needs it
    for _ in range(STEPS):
        b.step(zero(b))
        plain.step(zero(plain))
    assert np.array_equal(b.poses, plain.poses)
    assert np.array_equal(window_pixels(b), frame_of(b))
    b.close()
    assert not pygame.display.get_init()  # the last window closed: video system quit
    b.close()  # twice is harmless


def test_every_human_env_has_its_own_window_showing_its_own_swarm():
    a = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    b = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    a.reset(seed=1)
    b.reset(seed=2)
    a.step(zero(a))
    assert np.array_equal(window_pixels(a), frame_of(a))
    assert np.array_equal(window_pixels(b), frame_of(b))
    assert not np.array_equal(window_pixels(a), window_pixels(b))
    a.close()
    b.close()


def test_human_env_survives_other_code_quitting_pygame():
    env = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    env.reset(seed=0)
    pygame.quit()  # e.g. another library's window closing
    env.step(zero(env))  # reopens its window instead of raising after the physics step
    assert pygame.display.get_init()
    assert np.array_equal(window_pixels(env), frame_of(env))
    env.close()
    assert not pygame.display.get_init()


def test_human_window_opens_at_reset_before_any_physics_step():
    env = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    env.reset(seed=0)
    assert pygame.display.get_init()
    assert np.array_equal(window_pixels(env), frame_of(env))
    env.close()


def test_a_display_initialised_by_the_user_is_left_up():
    pygame.display.init()
    env = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    env.reset(seed=0)
    env.step(zero(env))
    env.close()
    assert pygame.display.get_init()


def test_aec_human_envs_close_independently():
    a = barswarm_v0.env(render_mode="human", **SMALL)
    b = barswarm_v0.env(render_mode="human", **SMALL)
    for env in (a, b):
        env.reset(seed=0)
        for _ in range(SMALL["n_bars"]):  # one cycle: both windows drawn
            env.step(np.zeros(3))
    a.close()
    for _ in range(STEPS * SMALL["n_bars"]):
        b.step(np.zeros(3))
    b.close()
    assert not pygame.display.get_init()


# ------------------------------------------------------------------ render_size bound (issue 12, item 9)
@pytest.mark.parametrize("size", [8193, 30000, 10**9])
def test_render_size_above_the_bound_is_refused(size):
    with pytest.raises(ValueError, match=rf"render_size={size} is invalid: must be .*<= 8192"):
        barswarm_v0.parallel_env(render_size=size)


def test_render_size_at_the_bound_is_accepted():
    assert barswarm_v0.parallel_env(render_size=8192).config.render_size == 8192


def test_a_human_env_dropped_without_close_does_not_keep_the_display_up():
    dropped = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    dropped.reset(seed=0)
    del dropped
    gc.collect()
    env = barswarm_v0.parallel_env(render_mode="human", **SMALL)
    env.reset(seed=0)
    env.close()
    assert not pygame.display.get_init()
