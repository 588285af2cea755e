"""The numpy backend's commands and out-of-bounds test against their references in ``actions``.

``NumpyBackend.commands`` computes ``body_to_world(clip(act, -1, 1))`` in fewer calls, with the cos and sin
its last snapshot kept for the same state, and skips its finiteness test and clip for actions its
``clipped`` found in [-1, 1]; ``NumpyBackend.clipped`` decides ``actions.clipped`` in a few calls when
nothing is outside. Oracles: ``actions.body_to_world`` and ``actions.clipped``, byte for byte.
"""

import numpy as np
import pytest

from barswarm_env import make_config
from barswarm_env.actions import body_to_world, clipped
from barswarm_env.columns import ANGLE, OMEGA, VX
from barswarm_env.graph import complete_edges
from barswarm_env.observations import ObservationLayout
from barswarm_env.snapshot import NumpyBackend


def _backend(n=6):
    cfg = make_config(n_bars=n)
    return cfg, NumpyBackend(cfg, ObservationLayout(cfg.n_slots))


def _expected(act, state, cfg):
    want = np.zeros((2 * len(act), 3))
    want[: len(act)] = state[:, VX : OMEGA + 1]
    body_to_world(np.clip(act, -1.0, 1.0), state[:, ANGLE], cfg, out=want[len(act) :])
    return want


@pytest.mark.parametrize("snapshot_first", [True, False])
@pytest.mark.parametrize("tested", [True, False])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_commands_are_body_to_world_of_the_clipped_actions(snapshot_first, tested, dtype):
    cfg, backend = _backend()
    rng = np.random.default_rng(int(snapshot_first) + 2 * int(tested))
    for scale in (0.5, 1.0, 1.5, 1.0, 0.5):  # in range, at the bounds, beyond them
        state = rng.normal(0, 2, (cfg.n_bars, 6))
        if snapshot_first:  # the snapshot keeps this state's cos and sin for the commands
            backend.snapshot(state, complete_edges(cfg.n_bars))
        act = (rng.uniform(-scale, scale, (cfg.n_bars, 3))).astype(dtype)
        if scale == 1.0:
            act[0] = (-1.0, 1.0, -0.0)
        if tested:
            assert backend.clipped(act, -1.0, 1.0) is clipped(act, -1.0, 1.0)
        write = np.zeros((2 * cfg.n_bars, 3))
        assert backend.commands(act, state, write) is True
        assert write.tobytes() == _expected(act, state, cfg).tobytes()


def test_commands_refuse_non_finite_actions_even_after_the_test():
    cfg, backend = _backend()
    state = np.zeros((cfg.n_bars, 6))
    act = np.zeros((cfg.n_bars, 3))
    assert backend.clipped(act, -1.0, 1.0) is False
    act[2, 1] = np.nan  # another array than the one tested is tested again
    assert backend.commands(act.copy(), state, np.zeros((2 * cfg.n_bars, 3))) is False
    for bad in (np.nan, np.inf, -np.inf):
        act = np.zeros((cfg.n_bars, 3))
        act[1, 0] = bad
        assert backend.clipped(act, -1.0, 1.0) is False  # not finite: no warning, the step raises instead
        assert backend.commands(act, state, np.zeros((2 * cfg.n_bars, 3))) is False


@pytest.mark.parametrize("value", [0.5, 1.0, -1.0, 1.0000001, -3.0, np.nan, np.inf])
def test_clipped_is_actions_clipped(value):
    _, backend = _backend()
    act = np.zeros((6, 3))
    act[3, 2] = value
    assert backend.clipped(act, -1.0, 1.0) is clipped(act, -1.0, 1.0)
    act[0, 0] = 2.0  # and one outside besides
    assert backend.clipped(act, -1.0, 1.0) is clipped(act, -1.0, 1.0)
