"""Helpers for service tests: start `python -m services.X` subprocesses, watch their metrics."""

from __future__ import annotations

import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal, TypeVar

import pytest
import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import Keys
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.messages import MetricsMsg
from mapf.wire.pubsub import BoundedSubscriber

ROOT = Path(__file__).resolve().parents[2]
T = TypeVar("T")


ZENOH_CLI = Path(sys.executable).parent / "zenoh"  # zenoh-cli, a dependency of ours


def zenoh_cli_subscribe(endpoint: str, key_expr: str) -> list[str]:
    """The real `zenoh` CLI as a client of `endpoint`, printing `key_expr`'s messages as JSON."""
    return [
        str(ZENOH_CLI), "--mode", "client", "--connect", endpoint,
        "--cfg", "scouting/multicast/enabled:false",
        "subscribe", "-k", key_expr, "--decoder", "mapf",
    ]


def lines_of(stream: IO[str] | None) -> queue.Queue[str]:
    """A queue fed with `stream`'s lines by a daemon thread: `get(timeout=…)` never hangs."""
    assert stream is not None
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        for line in stream:
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    return lines


def wait_until(
    pred: Callable[[], T | None | Literal[False]], timeout_s: float, what: str,
    step_s: float = 0.05,
) -> T:
    """pred()'s first truthy value, polling; AssertionError naming `what` after the timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout_s}s waiting for {what}")
        time.sleep(step_s)


@dataclass
class Proc:
    service: str
    id: str
    popen: subprocess.Popen[bytes]
    log: Path

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


@dataclass
class Services:
    """Starts services against the test router; `close` always kills what is left."""

    endpoint: str
    keys: Keys
    tmp: Path
    base_env: dict[str, str] = field(default_factory=dict)
    procs: list[Proc] = field(default_factory=list)

    def env(self, service_id: str, **extra: Any) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
        env.update({
            "MAPF_RUN": self.keys.run, "MAPF_ZENOH__MODE": "client",
            "MAPF_ZENOH__CONNECT": self.endpoint, "MAPF_PRESET": "tiny",
            "MAPF_SERVICE_ID": service_id, "MAPF_METRICS_INTERVAL_S": "0.5",
            "MAPF_TORCH_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1",
        })
        env.update(self.base_env)
        env.update({f"MAPF_{k.upper()}": str(v) for k, v in extra.items()})
        return env

    def start(self, service: str, service_id: str | None = None, **extra: Any) -> Proc:
        sid = service_id or f"{service}-{len(self.procs)}"
        return self.spawn(["-m", f"services.{service}"], service, sid, extra)

    def spawn(
        self, args: list[str], service: str, sid: str, extra: dict[str, Any],
        prefix: tuple[str, ...] = (),
    ) -> Proc:
        """`[*prefix] python ARGS` with the run's MAPF_* environment, output in <sid>.log."""
        log = self.tmp / f"{sid}.log"
        with log.open("ab") as fh:
            popen = subprocess.Popen(
                [*prefix, sys.executable, *args], cwd=ROOT,
                env=self.env(sid, **extra), stdout=fh, stderr=subprocess.STDOUT,
            )
        proc = Proc(service, sid, popen, log)
        self.procs.append(proc)
        return proc

    def stop(self, proc: Proc, sig: int | None = signal.SIGTERM, timeout_s: float = 10) -> int:
        """Send `sig` (None: it was sent already) and wait; the exit code."""
        if sig is not None and proc.popen.poll() is None:
            proc.popen.send_signal(sig)
        try:
            return proc.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.popen.kill()
            proc.popen.wait(5)
            raise AssertionError(f"{proc.id} did not stop within {timeout_s}s") from None

    def close(self) -> None:
        for p in self.procs:
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait(5)


S = TypeVar("S", bound=Services)


def run_services(svc: S, request: pytest.FixtureRequest) -> Iterator[S]:
    """Fixture body: yield `svc`, then kill what is left; keep logs (and print tails) on failure."""
    failed_before = request.session.testsfailed
    try:
        yield svc
    finally:
        svc.close()
        if request.session.testsfailed == failed_before:
            shutil.rmtree(svc.tmp, ignore_errors=True)
        else:
            for p in svc.procs:
                print(f"---- {p.id} (rc {p.popen.returncode}) {p.log}\n{p.output()[-3000:]}")


class Monitor:
    """The test's view of a run: latest metrics per (service, id), episode results, tokens."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.session, self.keys = session, keys  # held: a dropped session closes
        self.sub = BoundedSubscriber(session, keys.all_metrics(), maxsize=100_000)
        self.alive = LivelinessWatcher(session, keys.all_alive())
        self.latest: dict[tuple[str, str], MetricsMsg] = {}
        self.episodes: list[tuple[str, dict[str, Any]]] = []

    def poll(self) -> None:
        for r in self.sub.drain():
            m = decode(MetricsMsg, r.payload)
            self.latest[(m.service, m.id)] = m
            if m.episode_result is not None:
                self.episodes.append((m.id, dict(m.episode_result)))

    def counters(self, service: str, id: str) -> dict[str, int | float]:
        self.poll()
        m = self.latest.get((service, id))
        return dict(m.counters) if m is not None else {}

    def counter(self, service: str, id: str, name: str) -> int | float:
        return self.counters(service, id).get(name, 0)

    def wait_alive(self, service: str, id: str, timeout_s: float = 90) -> None:
        key = self.keys.alive(service, id)
        assert self.alive.wait(lambda m: key in m, timeout_s), f"{service}/{id} never came up"

    def wait_gone(self, service: str, id: str, timeout_s: float = 15) -> None:
        key = self.keys.alive(service, id)
        assert self.alive.wait(lambda m: key not in m, timeout_s), f"{service}/{id} still alive"

    def wait_counter(
        self, service: str, id: str, name: str, at_least: float, timeout_s: float = 60
    ) -> float:
        try:
            wait_until(lambda: self.counter(service, id, name) >= at_least, timeout_s, name)
        except AssertionError:
            raise AssertionError(
                f"{service}/{id}: {name} < {at_least} after {timeout_s}s; "
                f"counters {self.counters(service, id)}"
            ) from None
        return self.counter(service, id, name)

    def close(self) -> None:
        self.sub.close()
        self.alive.close()
