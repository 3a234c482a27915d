"""Liveliness: presence tokens of services and a watcher that tracks which are alive."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable

import zenoh


def declare_alive(session: zenoh.Session, key: str) -> zenoh.LivelinessToken:
    """A liveliness token on `key` (Keys.alive): gone < 1 s after this process dies.

    Keep a reference: a dropped token is undeclared at once (unlike callback subscribers).
    """
    return session.liveliness().declare_token(key)


def alive_now(session: zenoh.Session, key_expr: str, timeout_s: float = 1.0) -> set[str]:
    """Keys of the tokens alive now matching `key_expr` (a one-shot liveliness query)."""
    out: set[str] = set()
    for reply in session.liveliness().get(key_expr, timeout=timeout_s):
        if reply.ok is not None:
            out.add(str(reply.ok.key_expr))
    return out


class LivelinessWatcher:
    """Tracks which tokens under `key_expr` are alive; the callback only queues events.

    `history=True` reports tokens already alive at declaration. A vanished token may be a
    router restart, not a death (NOTES): callers should treat it as suspended for a while.
    """

    def __init__(self, session: zenoh.Session, key_expr: str, history: bool = True) -> None:
        self._events: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()  # rare: unbounded
        self._alive: set[str] = set()
        self._sub = session.liveliness().declare_subscriber(
            key_expr, self._on_sample, history=history
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._events.put((str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

    def poll(self) -> list[tuple[str, bool]]:
        """Apply and return the (key, alive) events since the last poll."""
        events: list[tuple[str, bool]] = []
        while True:
            try:
                key, up = self._events.get_nowait()
            except queue.Empty:
                return events
            (self._alive.add if up else self._alive.discard)(key)
            events.append((key, up))

    def members(self) -> set[str]:
        self.poll()
        return set(self._alive)

    def wait(self, pred: Callable[[set[str]], bool], timeout_s: float) -> bool:
        """Poll until pred(members) holds or the timeout passes; whether it held."""
        deadline = time.monotonic() + timeout_s
        while True:
            if pred(self.members()):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)

    def close(self) -> None:
        self._sub.undeclare()
