"""zenoh sessions: opening with retry, the services' runtime, an in-process router."""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time

import zenoh

from mapf.wire.settings import ServiceSettings, ZenohSettings, zenoh_config

log = logging.getLogger("mapf.wire")


class SessionError(RuntimeError):
    """No zenoh session could be opened in time."""


def open_session(
    conf: zenoh.Config | ZenohSettings | ServiceSettings,
    *,
    timeout_s: float | None = None,
    initial_s: float | None = None,
    max_s: float | None = None,
    stop: threading.Event | None = None,
) -> zenoh.Session:
    """zenoh.open with exponential backoff: a client open raises at once while no router is up.

    Retry limits come from the settings (connect_timeout_s, retry_initial_s, retry_max_s)
    unless given; a set `stop` event ends the retrying (SessionError) at once. Once open,
    zenoh itself reconnects and re-declares on router restarts.
    """
    z = conf.zenoh if isinstance(conf, ServiceSettings) else conf
    if isinstance(z, ZenohSettings):
        timeout_s = z.connect_timeout_s if timeout_s is None else timeout_s
        initial_s = z.retry_initial_s if initial_s is None else initial_s
        max_s = z.retry_max_s if max_s is None else max_s
        config = zenoh_config(z)
    else:
        config = z
    timeout_s = 30.0 if timeout_s is None else timeout_s
    delay = 0.1 if initial_s is None else initial_s
    max_s = 2.0 if max_s is None else max_s
    deadline = time.monotonic() + timeout_s
    attempt = 0
    while True:
        attempt += 1
        try:
            return zenoh.open(config)
        except zenoh.ZError as e:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SessionError(f"zenoh.open failed {attempt} times in {timeout_s}s: {e}") from e
            if attempt == 1:
                log.info("zenoh.open failed (%s); retrying for up to %.0fs", e, timeout_s)
            if stop is not None:
                if stop.wait(min(delay, left)):
                    raise SessionError("stopped while waiting for the router") from e
            else:
                time.sleep(min(delay, left))
            delay = min(delay * 2, max_s)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to 0, then release)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """tcp/<host>:<port> on a port that was free a moment ago."""
    return f"tcp/{host}:{free_port(host)}"


ROUTER_RUNTIME = "(rx: (worker_threads: 8))"
# Every zenoh runtime of a service on one thread: each message then wakes one zenoh thread
# on each side instead of three (link reader, two rx workers; measured with /proc's
# context-switch counts), which on 2 cores gave more env-steps/s (README "Assumptions").
SERVICE_RUNTIME = (
    "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), "
    "rx: (handover: app), net: (handover: app))"
)


class Router:
    """A router-mode Python session: a real router, no binary needed.

    `endpoint` is one endpoint or a list; None picks a free loopback port, unless the config
    file is given, whose own listen endpoints then stand (`endpoints` is then empty).
    """

    def __init__(
        self, endpoint: str | list[str] | None = None, config_file: str | None = None
    ) -> None:
        # zenoh reads incoming traffic on 2 threads by default, and closing a session whose
        # link died (no FIN) blocks one ~10 s: two workers behind one cut link froze the whole
        # router, which then expired every session (measured, tests/system/test_multihost.py).
        # Read by zenoh when the process opens its first session; then taken out again, so
        # the services `mapf up` starts do not inherit it: 8 threads in each of them cost
        # ~8% env-steps/s on 2 cores (more threads, more wake-ups; SERVICE_RUNTIME).
        user_set = "ZENOH_RUNTIME" in os.environ
        os.environ.setdefault("ZENOH_RUNTIME", ROUTER_RUNTIME)
        try:
            self._open(endpoint, config_file)
        finally:
            if not user_set:
                os.environ.pop("ZENOH_RUNTIME", None)

    def _open(self, endpoint: str | list[str] | None, config_file: str | None) -> None:
        fixed = [endpoint] if isinstance(endpoint, str) else endpoint
        tries = 1 if fixed is not None or config_file else 5  # a free port may be taken meanwhile
        last: Exception | None = None
        for _ in range(tries):
            eps = fixed if fixed is not None else ([] if config_file else [free_tcp_endpoint()])
            conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
            conf.insert_json5("mode", json.dumps("router"))
            if eps:
                conf.insert_json5("listen/endpoints", json.dumps(eps))
            conf.insert_json5("scouting/multicast/enabled", "false")
            try:
                self.session = zenoh.open(conf)
            except zenoh.ZError as e:
                last = e
                continue
            self.endpoints = list(eps)
            self.endpoint = eps[0] if eps else ""
            return
        raise SessionError(f"router could not listen: {last}")

    def close(self) -> None:
        self.session.close()

    def __enter__(self) -> Router:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
