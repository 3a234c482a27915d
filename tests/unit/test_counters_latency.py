"""Latencies: percentile gauges over a bounded window of the last durations."""

from __future__ import annotations

from services.counters import Latencies


def test_percentiles_cover_the_last_window_only() -> None:
    lat = Latencies("step", window=100)
    assert lat.gauges() == {}
    for _ in range(1000):
        lat.add(1.0)  # old, slow steps: they leave the window
    for i in range(100):
        lat.add((i + 1) / 1000)  # 1 … 100 ms
    g = lat.gauges()
    assert g == {"step_ms_p50": 51.0, "step_ms_p99": 100.0, "step_ms_max": 100.0}
