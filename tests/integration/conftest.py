"""Integration fixtures: one real router-mode zenoh session on a free loopback port per test run."""

from __future__ import annotations

import tempfile
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from mapf.wire.keys import Keys
from mapf.wire.session import Router, open_session
from mapf.wire.settings import ZenohSettings
from tests.integration.services_helpers import Monitor, Services, run_services


@pytest.fixture(scope="session")
def router_endpoint() -> Iterator[str]:
    """tcp/127.0.0.1:<port> of a router-mode Python session (no zenohd binary needed)."""
    router = Router()
    try:
        yield router.endpoint
    finally:
        router.close()


@pytest.fixture
def open_client(router_endpoint: str) -> Iterator[Callable[[], zenoh.Session]]:
    """Opens client sessions to the router; all are closed after the test."""
    sessions: list[zenoh.Session] = []

    def _open() -> zenoh.Session:
        s = open_session(ZenohSettings(mode="client", connect=[router_endpoint]), timeout_s=5)
        sessions.append(s)
        return s

    yield _open
    for s in sessions:
        s.close()


@pytest.fixture
def keys() -> Keys:
    """Keys of a run name no other test uses, so tests never see each other's traffic."""
    return Keys(f"wiretest-{uuid.uuid4().hex[:8]}")


@pytest.fixture
def services(
    router_endpoint: str, keys: Keys, request: pytest.FixtureRequest
) -> Iterator[Services]:
    """Starts `python -m services.X` against the router; every process is killed afterwards.

    Logs and checkpoints go to a fresh /tmp/svc_* directory: removed if the test passed, else
    kept and the log tails printed (pytest shows them with the failure).
    """
    svc = Services(router_endpoint, keys, Path(tempfile.mkdtemp(prefix="svc_", dir="/tmp")))
    yield from run_services(svc, request)


@pytest.fixture
def monitor(open_client: Callable[[], zenoh.Session], keys: Keys) -> Iterator[Monitor]:
    """Metrics, episode results and liveliness of the test's run, seen from a client session."""
    mon = Monitor(open_client(), keys)
    try:
        yield mon
    finally:
        mon.close()
