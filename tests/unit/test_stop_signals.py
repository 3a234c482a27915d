"""The services' SIGTERM/SIGINT handler: set the stop event once, never re-enter itself."""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from services.common import StopEvent, stop_on_signals


@pytest.fixture
def restore_handlers() -> Iterator[None]:
    old = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGTERM, old[0])
    signal.signal(signal.SIGINT, old[1])


class Probe(StopEvent):
    """An event that records what a signal arriving inside its set() would run."""

    def __init__(self) -> None:
        super().__init__()
        self.during_set: list[object] = []

    def set(self) -> None:
        self.during_set.append(signal.getsignal(signal.SIGTERM))
        self.during_set.append(signal.getsignal(signal.SIGINT))
        super().set()


@pytest.mark.usefixtures("restore_handlers")
def test_the_first_signal_restores_the_defaults_before_it_sets_the_event() -> None:
    probe = Probe()
    assert stop_on_signals(probe) is probe
    handler = signal.getsignal(signal.SIGTERM)
    assert callable(handler) and signal.getsignal(signal.SIGINT) is handler
    handler(signal.SIGTERM, None)
    assert probe.is_set()
    # A second signal inside set() gets the default action, not this handler again (which
    # would wait for ever on the event's lock that the first call holds).
    assert probe.during_set == [signal.SIG_DFL, signal.default_int_handler]
