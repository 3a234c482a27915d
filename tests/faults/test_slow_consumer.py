"""A slow consumer (a viewer, a recorder on a slow disk) of what those subscribe to — every
θ⁻, every worker's Σθ (both large, sent with BLOCK), every metrics message: it drops and
counts on its own side, the router closes nobody's session, training keeps its speed."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
from statistics import mean
from typing import Any

import pytest
import zenoh

from mapf.wire.keys import Keys
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.pubsub import BoundedSubscriber
from tests.faults.test_sigterm_under_load import newest_version
from tests.integration.services_helpers import ROOT, Monitor, Services, wait_until

pytestmark = pytest.mark.slow
WINDOW_S = 12.0
SLOW_RATE_PER_S = 2.0  # samples handled a second per subscription, a fraction of the traffic
KEEPS_SPEED = 0.90  # env-steps/s with the slow consumer ÷ without, at least


def env_steps_per_s(monitor: Monitor, seconds: float) -> float:
    """The env worker's global-step rate over `seconds` (its gauge, published every 0.5 s)."""
    start = monitor.counter("env_worker", "env1", "global_step")
    t0 = time.monotonic()
    time.sleep(seconds)
    steps = monitor.counter("env_worker", "env1", "global_step") - start
    return steps / (time.monotonic() - t0)


def with_slow_consumer(services: Services, keys: Keys, monitor: Monitor) -> tuple[float, Any]:
    """env-steps/s over a window while the slow consumer runs, and its own JSON report."""
    slow = subprocess.Popen(
        [sys.executable, "-m", "tests.faults.slow_consumer", services.endpoint,
         str(SLOW_RATE_PER_S), keys.all_targets(), keys.team_weights("0"), keys.all_metrics()],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert slow.stdout is not None and slow.stdout.readline().strip() == "ready"
        rate = env_steps_per_s(monitor, WINDOW_S)
    finally:
        slow.terminate()
        out, _ = slow.communicate(timeout=30)
    return rate, json.loads(out.strip().splitlines()[-1])


def test_a_slow_consumer_drops_on_its_side_and_slows_nobody(
    services: Services, monitor: Monitor, open_client: Callable[[], zenoh.Session], keys: Keys
) -> None:
    client = open_client()
    tokens = LivelinessWatcher(client, keys.all_alive())
    targets = BoundedSubscriber(client, keys.target("0"), maxsize=10_000)
    procs = [services.start("replay", "rep"), services.start("target_averager", "avg"),
             services.start("agent_worker", "w1"), services.start("agent_worker", "w2")]
    for p in procs:
        monitor.wait_alive(p.service, p.id)
    procs.append(services.start("env_worker", "env1"))
    monitor.wait_alive("env_worker", "env1")
    seen: list[int] = []
    # Past the first rounds: the run's speed settles once the replay serves full batches.
    wait_until(lambda: newest_version(targets, seen) >= 6, 150,
               "θ⁻ version 6 (training under way)", step_s=0.2)
    tokens.poll()  # the tokens so far; from here on none may vanish

    # Windows without and with the consumer in turn, so a drift of the run's speed cancels.
    off, on, reports = [env_steps_per_s(monitor, WINDOW_S)], [], []
    for _ in range(2):
        rate, report = with_slow_consumer(services, keys, monitor)
        on.append(rate)
        reports.append(report)
        off.append(env_steps_per_s(monitor, WINDOW_S))
    lost = [key for key, up in tokens.poll() if not up]
    print(f"env-steps/s without the slow consumer {[round(r, 1) for r in off]}, with it "
          f"{[round(r, 1) for r in on]} (×{mean(on) / mean(off):.3f}); it {reports}")

    for report in reports:
        assert report["dropped"] > 0 and report["handled"] > 0, report
        assert report["received"] >= report["dropped"] + report["handled"], report
    assert lost == [], f"tokens vanished while the slow consumer ran: {lost}"
    assert all(p.popen.poll() is None for p in procs)
    for p in procs:  # nobody dropped anything on its side because of the slow one
        assert monitor.counter(p.service, p.id, "rejected") == 0, monitor.counters(p.service, p.id)
    assert mean(on) >= KEEPS_SPEED * mean(off), (off, on)
