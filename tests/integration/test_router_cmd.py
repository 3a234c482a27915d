"""`mapf router`: a router clients reach, a clean exit on SIGTERM, clear errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

from mapf.wire.session import free_tcp_endpoint, open_session
from mapf.wire.settings import ZenohSettings
from tests.integration.services_helpers import ROOT


def test_router_serves_clients_and_stops_on_sigterm() -> None:
    ep = free_tcp_endpoint()
    proc = subprocess.Popen([sys.executable, "-m", "mapf.cli", "router", "--listen", ep],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        assert f"listening on {ep}" in proc.stdout.readline()
        s = open_session(ZenohSettings(mode="client", connect=[ep]), timeout_s=10)
        try:
            assert s.info.routers_zid(), "the client sees no router"
        finally:
            s.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_router_rejects_a_missing_config_and_a_taken_port() -> None:
    done = subprocess.run([sys.executable, "-m", "mapf.cli", "router", "--config", "/no/such"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "/no/such: no such file" in done.stderr
    ep = free_tcp_endpoint()
    first = subprocess.Popen([sys.executable, "-m", "mapf.cli", "router", "--listen", ep],
                             cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert first.stdout is not None and "listening" in first.stdout.readline()
        second = subprocess.run([sys.executable, "-m", "mapf.cli", "router", "--listen", ep],
                                cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert second.returncode == 2 and "could not listen" in second.stderr
    finally:
        first.terminate()
        first.wait(10)


ROUTER_ENV_PROBE = """
import os, sys
from mapf.wire.session import Router
r = Router()
print(os.environ.get("ZENOH_RUNTIME", "unset"))
r.close()
"""


def test_router_runtime_stays_in_the_router_process() -> None:
    """Services `mapf up` starts must not inherit the router's 8 receive threads."""
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    done = subprocess.run([sys.executable, "-c", ROUTER_ENV_PROBE], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "unset"
    mine = "(rx: (worker_threads: 3))"  # a user's own setting is left alone
    done = subprocess.run([sys.executable, "-c", ROUTER_ENV_PROBE], cwd=ROOT,
                          env={**env, "ZENOH_RUNTIME": mine}, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == mine
