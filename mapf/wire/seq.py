"""(producer, epoch, seq) stamps on the sending side, and loss counting from seq gaps on receipt."""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import TypedDict

from mapf.wire.keys import check_id


class Stamp(TypedDict):
    """The header every Message carries: `Msg(**stamp, ...)`."""

    producer: str
    epoch: int
    seq: int


def new_epoch() -> int:
    """A producer incarnation number: milliseconds since the Unix epoch, so restarts increase."""
    return time.time_ns() // 1_000_000


class Stamper:
    """Header fields for one producer: seq counts from 0 separately on each stream (key).

    Per stream, because a receiver sees only some of a producer's keys: one global counter
    would show every message sent elsewhere as a loss.
    """

    def __init__(self, producer: str, epoch: int | None = None) -> None:
        self.producer = check_id(producer, "producer")
        self.epoch = new_epoch() if epoch is None else int(epoch)
        self._next: defaultdict[str, int] = defaultdict(int)
        self._lock = threading.Lock()

    def stamp(self, stream: str = "") -> Stamp:
        """{producer, epoch, seq} for the next message on `stream`: `Msg(**stamp, ...)`."""
        with self._lock:
            seq = self._next[stream]
            self._next[stream] = seq + 1
        return Stamp(producer=self.producer, epoch=self.epoch, seq=seq)


@dataclass
class _Last:
    epoch: int
    seq: int


class SeqTracker:
    """Counts lost (gaps), stale (older epoch) and reordered/duplicate messages per producer.

    The first message seen from a producer (or from a new epoch of it) sets the baseline:
    whatever was sent before this receiver listened is not counted as lost.
    """

    def __init__(self) -> None:
        self._last: dict[tuple[str, str], _Last] = {}
        self.gaps = 0
        self.stale = 0
        self.reordered = 0
        self.restarts = 0
        self._lock = threading.Lock()

    def observe(self, producer: str, epoch: int, seq: int, stream: str = "") -> int:
        """Record one message; returns how many were lost just before it (0 if none)."""
        with self._lock:
            last = self._last.get((producer, stream))
            if last is None or epoch > last.epoch:
                if last is not None:
                    self.restarts += 1
                self._last[(producer, stream)] = _Last(epoch, seq)
                return 0
            if epoch < last.epoch:
                self.stale += 1
                return 0
            if seq <= last.seq:
                self.reordered += 1
                return 0
            lost = seq - last.seq - 1
            self.gaps += lost
            last.seq = seq
            return lost

    def counters(self) -> dict[str, int]:
        with self._lock:
            return {
                "seq_gaps": self.gaps, "seq_stale": self.stale,
                "seq_reordered": self.reordered, "producer_restarts": self.restarts,
            }

    def state(self) -> list[list[str | int]]:
        """[producer, stream, epoch, seq] of the last message seen per stream (JSON-able).

        A receiver that restarts (replay after a crash) restores it, so whatever was sent
        while it was down, or received after its last checkpoint, shows up as gaps.
        """
        with self._lock:
            return [[p, s, v.epoch, v.seq] for (p, s), v in self._last.items()]

    def restore(self, state: list[list[str | int]]) -> None:
        """Baselines from `state()`; counters stay as they are."""
        with self._lock:
            for producer, stream, epoch, seq in state:
                self._last[(str(producer), str(stream))] = _Last(int(epoch), int(seq))
