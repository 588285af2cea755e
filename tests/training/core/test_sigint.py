"""``training.core.sigint``: a SIGINT during a checkpoint write is raised after it, not inside (``sigint_deferred``);
while a run trains it is noted and raised at the trainer's next step, never lost (``SigintRequest``).

Each test sets the SIGINT handler it starts from (the process running the tests may have been
started with SIGINT ignored, as background jobs of a non-interactive shell are) and restores it.
"""

import signal
import sys

import pytest

from training.core.sigint import SigintRequest, sigint_deferred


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


# ``SigintRequest``: while a run trains, Ctrl-C is noted and acted on at the trainer's next step.


def test_the_first_sigint_is_noted_and_raised_where_the_trainer_asks(sigint_handler):
    with SigintRequest() as request:
        signal.raise_signal(signal.SIGINT)  # noted: nothing raised here
        assert request.requested
        with pytest.raises(KeyboardInterrupt):
            request.raise_if_requested()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is back


def test_a_second_sigint_aborts_at_once(sigint_handler):
    with SigintRequest():
        signal.raise_signal(signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)


class _SignalsWhenCollected:
    """An object whose finaliser receives SIGINT: the handler then runs inside ``__del__``."""

    def __del__(self):
        signal.raise_signal(signal.SIGINT)


def test_a_sigint_whose_handler_runs_in_a_finaliser_is_lost_by_python_and_kept_by_the_request(
    sigint_handler, monkeypatch
):
    lost = []
    monkeypatch.setattr(sys, "unraisablehook", lambda info: lost.append(info.exc_type))
    _SignalsWhenCollected()  # collected at once: Python's KeyboardInterrupt is raised in __del__ and ignored
    assert lost == [KeyboardInterrupt]  # the loss the request exists for (nothing reached this frame)
    with SigintRequest() as request:
        _SignalsWhenCollected()
        assert request.requested  # noted, to be raised at the trainer's next step
    assert lost == [KeyboardInterrupt]


def test_a_signal_held_back_by_a_write_inside_the_request_is_noted_not_raised(sigint_handler):
    with SigintRequest() as request:
        with sigint_deferred():
            signal.raise_signal(signal.SIGINT)
            assert not request.requested  # held back during the write
        assert request.requested  # passed on at the write's end, raised at the next step


@pytest.mark.parametrize("sigint_handler", [signal.SIG_IGN], indirect=True)
def test_the_request_leaves_an_ignored_sigint_ignored(sigint_handler):
    with SigintRequest() as request:
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        signal.raise_signal(signal.SIGINT)
    assert not request.requested and signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_stop_on_sigint_raises_at_the_step_after_the_signal(sigint_handler):
    pytest.importorskip("stable_baselines3")
    from training.sb3.callbacks import StopOnSigint

    with SigintRequest() as request:
        callback = StopOnSigint(request)
        assert callback._on_step() is True  # no signal: training goes on
        signal.raise_signal(signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            callback._on_step()
