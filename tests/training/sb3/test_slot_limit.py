"""``training.sb3.slot_limit``: cutting observations to the nearest trained slots, the scenario blocks kept."""

from __future__ import annotations

import numpy as np
import pytest

from barswarm_env.observations import NEIGHBOR

pytest.importorskip("stable_baselines3")

from training import PRETRAINED_SET_DIR, load_policy  # noqa: E402
from training.sb3.slot_limit import nearest_slots  # noqa: E402

OWN, TAIL = 4, 5


def _obs(n_slots: int, tail: int = TAIL, rows: int = 3) -> np.ndarray:
    """Rows whose every entry names its place: own block 1xx, slot k's fields (k+1)*1000 + field, tail 9xx."""
    own = np.tile(100.0 + np.arange(OWN), (rows, 1))
    slots = np.concatenate([(k + 1) * 1000.0 + np.arange(NEIGHBOR.size) for k in range(n_slots)] or [np.zeros(0)])
    end = 900.0 + np.arange(tail)
    return np.hstack((own, np.tile(slots, (rows, 1)), np.tile(end, (rows, 1)))).astype(np.float32)


def test_more_slots_than_the_limit_keep_the_own_block_the_first_slots_and_the_blocks():
    cut = nearest_slots(_obs(9), OWN, TAIL, 4)
    np.testing.assert_array_equal(cut, _obs(4))
    assert cut.shape == (3, OWN + 4 * NEIGHBOR.size + TAIL)


def test_without_scenario_blocks_the_cut_ends_after_the_kept_slots():
    np.testing.assert_array_equal(nearest_slots(_obs(9, tail=0), OWN, 0, 2), _obs(2, tail=0))


@pytest.mark.parametrize("n_slots", [0, 3, 4])
def test_at_most_the_limit_the_observation_is_returned_unchanged(n_slots):
    obs = _obs(n_slots)
    assert nearest_slots(obs, OWN, TAIL, 4) is obs


def test_a_width_that_is_not_whole_slots_is_refused():
    with pytest.raises(ValueError, match=r"observation width 22 is not own_size=4 plus whole slots of 7 plus 5"):
        nearest_slots(_obs(2)[:, :-1], OWN, TAIL, 1)


def test_all_slots_must_be_a_bool():
    with pytest.raises(TypeError, match=r"all_slots='yes' is invalid: True or False"):
        load_policy(PRETRAINED_SET_DIR, all_slots="yes")
