"""On an open session: bounded-queue subscribers and queryables, gets, publishers."""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, TypeVar

import zenoh

from mapf.wire.codec import encode
from mapf.wire.messages import Message

log = logging.getLogger("mapf.wire")
T = TypeVar("T")


@dataclass(frozen=True)
class Received:
    """What a callback hands over: the key and a copy of the payload (put/delete/reply/error)."""

    key: str
    payload: bytes
    kind: str = "put"


class _Counter:
    def __init__(self) -> None:
        self.value = 0
        self._lock = threading.Lock()

    def add(self, n: int = 1) -> None:
        with self._lock:
            self.value += n


def direct(
    fn: Callable[[T], Any], drop: Callable[[], Any] | None = None
) -> zenoh.handlers.Callback[T]:
    """A zenoh callback run on the zenoh thread that received the item (`indirect=False`).

    zenoh-python's default hands every item to a Python thread of its own first (and starts
    a new thread for every `get`): one more wake-up and GIL hand-off per message. Measured on
    2 cores, a get call took 74 µs direct and 210 µs indirect. Our callbacks only copy the
    bytes into a queue and never call zenoh, so they are safe to run directly (NOTES).
    """
    return zenoh.handlers.Callback(fn, drop, indirect=False)


class BoundedSubscriber:
    """Subscriber whose callback only copies the sample into a bounded queue.

    Never work inside a zenoh callback (NOTES): a slow callback stalls BLOCK publishers and
    the router drops the session. When the queue is full the sample is dropped and counted.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        maxsize: int = 1024,
        wake: threading.Event | None = None,
    ) -> None:
        self.key_expr = key_expr
        self.queue: queue.Queue[Received] = queue.Queue(maxsize)
        self._dropped = _Counter()
        self._received = _Counter()
        self._wake = wake  # set on a sample: one event can wake a loop over many sources
        self._wake_at = 1  # ...once this many wait (see `wake_when`)
        self._sub = session.declare_subscriber(key_expr, direct(self._on_sample))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        kind = "delete" if sample.kind == zenoh.SampleKind.DELETE else "put"
        self._received.add()
        try:
            self.queue.put_nowait(Received(str(sample.key_expr), sample.payload.to_bytes(), kind))
        except queue.Full:
            self._dropped.add()
        if self._wake is not None and self.queue.qsize() >= self._wake_at:
            self._wake.set()

    def wake_when(self, n: int) -> bool:
        """Set `wake` only once `n` samples wait; True if they already do (do not sleep then).

        A reader owed n replies sleeps through the first n-1: on a busy 2-core box each
        wake-up costs a preemption of some other process and a cold cache (README "Why").
        """
        self._wake_at = max(1, n)
        # Queue before reading _wake_at in the callback, _wake_at before the queue here:
        # one of the two sees the other, so the last sample is never slept through.
        return self.queue.qsize() >= self._wake_at

    @property
    def dropped(self) -> int:
        return self._dropped.value

    @property
    def received(self) -> int:
        return self._received.value

    def get(self, timeout: float | None = None) -> Received | None:
        """Next sample, waiting up to `timeout` seconds (None = forever); None on timeout."""
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self, limit: int = 1 << 30) -> list[Received]:
        """Everything queued now (up to `limit`), without waiting."""
        out: list[Received] = []
        while len(out) < limit:
            try:
                out.append(self.queue.get_nowait())
            except queue.Empty:
                break
        return out

    def close(self) -> None:
        self._sub.undeclare()

    def __enter__(self) -> BoundedSubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class QueryQueue:
    """Queryable whose callback only queues the Query; a worker thread replies later.

    A full queue drops the query (the querier times out) and counts it.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        maxsize: int = 64,
        wake: threading.Event | None = None,
    ) -> None:
        self.key_expr = key_expr
        self.queue: queue.Queue[zenoh.Query] = queue.Queue(maxsize)
        self._dropped = _Counter()
        self._received = _Counter()
        self._wake = wake
        self._qbl = session.declare_queryable(key_expr, direct(self._on_query))

    def _on_query(self, q: zenoh.Query) -> None:
        self._received.add()
        try:
            self.queue.put_nowait(q)
        except queue.Full:
            self._dropped.add()  # the dropped Query object finalises it: no reply, no hang
        if self._wake is not None:
            self._wake.set()

    @property
    def received(self) -> int:
        return self._received.value

    @property
    def dropped(self) -> int:
        return self._dropped.value

    def get(self, timeout: float | None = None) -> zenoh.Query | None:
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        self._qbl.undeclare()


def query(
    session: zenoh.Session,
    selector: str,
    *,
    payload: bytes | None = None,
    timeout_s: float = 1.0,
    all_targets: bool = False,
) -> list[Received]:
    """All replies to a get (kind 'reply' or 'error'), collected until the timeout or the end.

    `all_targets` asks every matching queryable (a wildcard over many services), not one.
    """
    out: list[Received] = []
    target = zenoh.QueryTarget.ALL if all_targets else None
    for reply in session.get(selector, payload=payload, timeout=timeout_s, target=target):
        if reply.ok is not None:
            out.append(Received(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), "reply"))
        elif reply.err is not None:
            out.append(Received(selector, reply.err.payload.to_bytes(), "error"))
    return out


class Publishers:
    """Publishers declared once per (key, congestion control, priority), reused (zenoh #1518)."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self._pubs: dict[tuple[str, bool, bool], zenoh.Publisher] = {}
        self._lock = threading.Lock()

    def get(self, key: str, block: bool = False, urgent: bool = False) -> zenoh.Publisher:
        """BLOCK for large payloads: with DROP a large put can vanish silently (zenoh #2258).

        `urgent` puts go at INTERACTIVE_HIGH, in a queue of their own ahead of the bulk data.
        """
        with self._lock:
            pub = self._pubs.get((key, block, urgent))
            if pub is None:
                cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
                prio = zenoh.Priority.INTERACTIVE_HIGH if urgent else zenoh.Priority.DATA
                pub = self.session.declare_publisher(key, congestion_control=cc, priority=prio)
                self._pubs[(key, block, urgent)] = pub
            return pub

    def put(self, key: str, payload: bytes, block: bool = False, urgent: bool = False) -> None:
        self.get(key, block, urgent).put(payload)

    def publish(self, key: str, msg: Message) -> int:
        """Encode and put `msg` with its kind's congestion control and priority; its size."""
        data = encode(msg)
        self.put(key, data, msg.BLOCK, msg.URGENT)
        return len(data)

    def publish_all(self, items: Iterable[tuple[str, Message]]) -> None:
        """`publish` each (key, msg), all encoded before the first put.

        The first put wakes zenoh's thread, which then finds the others already queued: one
        wake-up for the lot instead of one each (README "Why").
        """
        encoded = [(key, msg, encode(msg)) for key, msg in items]
        for key, msg, data in encoded:
            self.put(key, data, msg.BLOCK, msg.URGENT)

    def close(self) -> None:
        with self._lock:
            for pub in self._pubs.values():
                pub.undeclare()
            self._pubs.clear()


def undeclare_all(*objs: Any) -> None:
    """Undeclare/close each object, logging (not raising) failures: for shutdown paths."""
    for o in objs:
        try:
            (o.undeclare if hasattr(o, "undeclare") else o.close)()
        except Exception:
            log.exception("undeclare of %r failed", o)


MATCH_SETTLE_S = 0.5


def matching(pub: zenoh.Publisher) -> bool:
    """Whether some subscriber matches `pub` now.

    zenoh-python 1.10 returns a MatchingStatus (its stub says bool); the object itself is
    always truthy, so only its `.matching` says anything.
    """
    status: Any = pub.matching_status
    return bool(getattr(status, "matching", status))


def wait_matching(pub: zenoh.Publisher, timeout_s: float, settle_s: float = MATCH_SETTLE_S
                  ) -> bool:
    """Wait until some subscriber matches `pub`: puts sent before that reach nobody.

    Then `settle_s` more: through a router, puts sent right after the match turned true were
    sometimes never delivered (2 of 20 runs of tests/integration/test_wire_zenoh.py on 2 busy
    cores, with the router and both clients in one process; none of 20 with 0.5 s).
    """
    deadline = time.monotonic() + timeout_s
    while not matching(pub):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    time.sleep(settle_s)
    return True
