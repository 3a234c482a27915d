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


class Latencies:
    """The last `window` durations of one repeated operation, for percentile gauges."""

    def __init__(self, name: str, window: int = 2000) -> None:
        self.name, self._window = name, window
        self._ms: list[float] = []
        self._lock = threading.Lock()

    def add(self, seconds: float) -> None:
        with self._lock:
            self._ms.append(seconds * 1e3)
            if len(self._ms) > 2 * self._window:  # trimmed in bulk: cheap per call
                del self._ms[: -self._window]

    def gauges(self) -> dict[str, int | float]:
        """{NAME_ms_p50, NAME_ms_p99, NAME_ms_max} over the window (empty before the first)."""
        with self._lock:
            last = sorted(self._ms[-self._window:])
        if not last:
            return {}
        def at(q: float) -> float:
            return round(last[min(len(last) - 1, int(q * len(last)))], 3)
        return {f"{self.name}_ms_p50": at(0.5), f"{self.name}_ms_p99": at(0.99),
                f"{self.name}_ms_max": round(last[-1], 3)}
