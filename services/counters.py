"""A service's named counters: bumped by its main loop, read by its metrics thread."""

from __future__ import annotations

import threading


class Counters:
    """Named counters and gauges: bumped by the main loop, read by the metrics thread."""

    def __init__(self) -> None:
        self._values: dict[str, int | float] = {}
        self._lock = threading.Lock()

    def zero(self, *names: str) -> None:
        """Declare counters at 0, so metrics show them before the first event."""
        with self._lock:
            for name in names:
                self._values.setdefault(name, 0)

    def inc(self, name: str, n: int | float = 1) -> None:
        with self._lock:
            self._values[name] = self._values.get(name, 0) + n

    def set(self, name: str, value: int | float) -> None:
        with self._lock:
            self._values[name] = value

    def get(self, name: str) -> int | float:
        with self._lock:
            return self._values.get(name, 0)

    def snapshot(self) -> dict[str, int | float]:
        with self._lock:
            return dict(self._values)
