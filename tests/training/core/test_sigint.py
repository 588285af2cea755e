"""``training.core.sigint.sigint_deferred``: a SIGINT during a checkpoint write is raised after it, not inside.

Each test sets the SIGINT handler it starts from (the process running the tests may have been
started with SIGINT ignored, as background jobs of a non-interactive shell are) and restores it.
"""

import signal

import pytest

from training.core.sigint import sigint_deferred


@pytest.fixture
def sigint_handler(request):
    """Install ``request.param`` (default: Python's own ``default_int_handler``) for the test, then restore."""
    handler = getattr(request, "param", signal.default_int_handler)
    previous = signal.signal(signal.SIGINT, handler)
    yield handler
    signal.signal(signal.SIGINT, previous)


def test_a_sigint_inside_the_block_is_raised_once_the_block_ends(sigint_handler):
    steps = []
    with pytest.raises(KeyboardInterrupt):
        with sigint_deferred():
            signal.raise_signal(signal.SIGINT)  # noted, not raised: the write goes on
            steps.append("written")
        steps.append("after the block")  # never reached: the noted signal is raised at the block's end
    assert steps == ["written"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is back


def test_without_a_signal_the_block_changes_nothing(sigint_handler):
    with sigint_deferred():
        assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_handler_of_the_program_gets_the_deferred_signal_once():
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        with sigint_deferred():
            signal.raise_signal(signal.SIGINT)
            assert received == []  # held back inside the block
        assert received == [signal.SIGINT]
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("sigint_handler", [signal.SIG_IGN], indirect=True)
def test_an_ignored_sigint_stays_ignored(sigint_handler):
    with sigint_deferred():
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        signal.raise_signal(signal.SIGINT)  # ignored: nothing is noted, nothing raised
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
