"""``training.core.sigint.sigint_deferred``: a SIGINT during a checkpoint write is raised after it, not inside."""

import signal

import pytest

from training.core.sigint import sigint_deferred


def test_a_sigint_inside_the_block_is_raised_once_the_block_ends():
    steps = []
    with pytest.raises(KeyboardInterrupt):
        with sigint_deferred():
            signal.raise_signal(signal.SIGINT)  # noted, not raised: the write goes on
            steps.append("written")
        steps.append("after the block")  # never reached: the noted signal is raised at the block's end
    assert steps == ["written"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is back


def test_without_a_signal_the_block_changes_nothing():
    with sigint_deferred():
        assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
