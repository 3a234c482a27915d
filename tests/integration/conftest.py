"""Integration fixtures: one real router-mode zenoh session on a free loopback port per test run."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator

import pytest
import zenoh

from mapf.wire.keys import Keys
from mapf.wire.session import Router, open_session
from mapf.wire.settings import ZenohSettings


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
