"""A query kept in flight while the caller works: replies are collected by a callback."""

from __future__ import annotations

import threading

import zenoh

from mapf.wire.pubsub import Received, direct


class InFlightQuery:
    """At most one get at a time; `start` sends it, `result` is None until it has finished.

    The zenoh callback only appends the copied payload; `drop` (called by zenoh when the query
    is final: all replies in, or the timeout) marks it done and sets `wake`, if given.
    """

    def __init__(self, session: zenoh.Session, wake: threading.Event | None = None) -> None:
        self.session = session
        self._wake = wake
        self._lock = threading.Lock()
        self._replies: list[Received] = []
        self._done = threading.Event()
        self._busy = False
        self.started = 0

    @property
    def busy(self) -> bool:
        """A query has been sent and its result not taken yet."""
        return self._busy

    def start(self, selector: str, timeout_s: float = 2.0, payload: bytes | None = None) -> None:
        if self._busy:
            raise RuntimeError("InFlightQuery.start: a query is already in flight")
        self._busy = True
        self._done.clear()
        self._replies = []
        self.started += 1
        self.session.get(
            selector, direct(self._on_reply, self._on_done), payload=payload, timeout=timeout_s
        )

    def _on_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            r = Received(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), "reply")
        elif reply.err is not None:
            r = Received("", reply.err.payload.to_bytes(), "error")
        else:
            return
        with self._lock:
            self._replies.append(r)

    def _on_done(self) -> None:
        self._done.set()
        if self._wake is not None:
            self._wake.set()

    def result(self) -> list[Received] | None:
        """The replies (maybe none) once the query is final, freeing the slot; else None."""
        if not self._busy or not self._done.is_set():
            return None
        self._busy = False
        with self._lock:
            out, self._replies = self._replies, []
        return out

    def wait(self, timeout_s: float) -> list[Received] | None:
        """`result()` after waiting up to `timeout_s` for the query to finish."""
        if self._busy:
            self._done.wait(timeout_s)
        return self.result()
