"""The router killed and started again mid-run (services joined to a standalone `mapf router`,
as under compose): every service reconnects by itself, none restarts, training resumes within
10 s of the router's return, and the messages lost meanwhile are counted from seq gaps."""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapf.wire.keys import Keys
from mapf.wire.pubsub import BoundedSubscriber
from mapf.wire.session import free_tcp_endpoint, open_session
from mapf.wire.settings import ZenohSettings
from tests.faults.test_sigterm_under_load import newest_version
from tests.integration.services_helpers import ROOT, Monitor, Services, run_services, wait_until

pytestmark = pytest.mark.slow
RESUMES_WITHIN_S = 10.0
DOWN_S = 4.0


class RouterProc:
    """`mapf router --listen EP` in its own process, so that the test can kill and restart it."""

    def __init__(self, endpoint: str) -> None:
        self.endpoint = endpoint
        self.popen: subprocess.Popen[str] | None = None

    def start(self) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "mapf.cli", "router", "--listen", self.endpoint],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert self.popen.stdout is not None
        line = self.popen.stdout.readline()
        assert f"listening on {self.endpoint}" in line, line

    def kill(self) -> None:
        assert self.popen is not None
        self.popen.send_signal(signal.SIGKILL)
        self.popen.wait(10)


@pytest.fixture
def router() -> Iterator[RouterProc]:
    proc = RouterProc(free_tcp_endpoint())
    proc.start()
    try:
        yield proc
    finally:
        if proc.popen is not None and proc.popen.poll() is None:
            proc.popen.kill()
            proc.popen.wait(10)


@pytest.fixture
def own_services(
    router: RouterProc, request: pytest.FixtureRequest
) -> Iterator[Services]:
    keys = Keys("faults-router")
    tmp = Path(tempfile.mkdtemp(prefix="svc_", dir="/tmp"))
    yield from run_services(Services(router.endpoint, keys, tmp), request)


def test_services_ride_out_a_router_restart(router: RouterProc, own_services: Services) -> None:
    services, keys = own_services, own_services.keys
    client = open_session(ZenohSettings(mode="client", connect=[router.endpoint]), timeout_s=5)
    monitor = Monitor(client, keys)
    targets = BoundedSubscriber(client, keys.target("0"), maxsize=10_000)
    try:
        procs = [services.start("replay", "rep"), services.start("target_averager", "avg"),
                 services.start("agent_worker", "w1"), services.start("agent_worker", "w2")]
        for p in procs:
            monitor.wait_alive(p.service, p.id)
        procs.append(services.start("env_worker", "env1"))
        seen: list[int] = []
        wait_until(lambda: newest_version(targets, seen) >= 2, 150, "θ⁻ version 2",
                   step_s=0.2)
        pids = [p.popen.pid for p in procs]

        router.kill()
        time.sleep(DOWN_S)
        step_down = monitor.counter("env_worker", "env1", "global_step")
        version_down = newest_version(targets, seen)
        router.start()
        t_back = time.monotonic()

        # Training resumes: the env steps past where it stood and a newer θ⁻ round closes.
        wait_until(lambda: monitor.counter("env_worker", "env1", "global_step") > step_down + 20,
                   RESUMES_WITHIN_S, "env steps after the router's return", step_s=0.1)
        stepped_s = time.monotonic() - t_back
        wait_until(lambda: newest_version(targets, seen) > version_down, 60,
                   "a θ⁻ round after the router's return", step_s=0.1)
        round_s = time.monotonic() - t_back
        for p in procs:  # every token is back, no process restarted
            monitor.wait_alive(p.service, p.id, timeout_s=30)
            assert p.popen.poll() is None, p.output()[-2000:]
        assert [p.popen.pid for p in procs] == pids
        # Suspended, not dropped: both workers drive bodies again (acts from each arrive).
        acts = {w: monitor.counter("agent_worker", w, "acts_sent") for w in ("w1", "w2")}
        monitor.wait_counter("agent_worker", "w1", "acts_sent", acts["w1"] + 20, timeout_s=30)
        monitor.wait_counter("agent_worker", "w2", "acts_sent", acts["w2"] + 20, timeout_s=30)
        gaps = {p.id: monitor.counter(p.service, p.id, "seq_gaps") for p in procs}
        print(f"router down {DOWN_S}s: env stepping again {stepped_s:.1f}s and a θ⁻ round "
              f"{round_s:.1f}s after its return; seq gaps counted {gaps}")
        assert stepped_s <= RESUMES_WITHIN_S
        assert sum(gaps.values()) > 0, gaps  # what was lost while it was down is counted
    finally:
        targets.close()
        monitor.close()
        client.close()
