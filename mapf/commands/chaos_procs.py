"""`mapf chaos`'s processes: a killable standalone router, `mapf up` runs, tails of files."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from mapf.commands.launcher import PIDS, spawn_owned


class Tail:
    """The complete lines appended to a file since the last read (it may not exist yet)."""

    def __init__(self, path: Path) -> None:
        self.path, self._offset, self._rest = Path(path), 0, b""

    def lines(self) -> list[str]:
        try:
            with self.path.open("rb") as fh:
                fh.seek(self._offset)
                data = fh.read()
        except FileNotFoundError:
            return []
        self._offset += len(data)
        *whole, self._rest = (self._rest + data).split(b"\n")
        return [line.decode(errors="replace") for line in whole]

    def records(self) -> list[dict[str, Any]]:
        """The new lines of a JSONL file, parsed."""
        return [json.loads(line) for line in self.lines() if line.strip()]


class RouterProc:
    """`mapf router --listen ENDPOINT` as our child, so that it can be SIGKILLed and started
    again on the same port; its output goes to `log`."""

    def __init__(self, endpoint: str, log: Path) -> None:
        self.endpoint, self.log = endpoint, Path(log)
        self.popen: subprocess.Popen[bytes] | None = None

    @property
    def pid(self) -> int:
        assert self.popen is not None
        return self.popen.pid

    def start(self, timeout_s: float = 30.0) -> None:
        """Start it and wait until it listens; a port still held by the killed one is retried."""
        deadline = time.monotonic() + timeout_s
        while True:
            tail = Tail(self.log)
            tail.lines()  # only what this start writes counts
            self.popen = spawn_owned("mapf.cli", ["router", "--listen", self.endpoint],
                                     self.log, {})
            while self.popen.poll() is None and time.monotonic() < deadline:
                if any("listening on" in line for line in tail.lines()):
                    return
                time.sleep(0.05)
            if self.popen.poll() is None:  # up but silent past the deadline
                self.kill()
            if time.monotonic() >= deadline:
                raise RuntimeError(f"mapf chaos: the router on {self.endpoint} did not start "
                                   f"within {timeout_s:.0f}s (log {self.log})")
            time.sleep(0.5)

    def kill(self) -> int:
        """SIGKILL; returns its pid."""
        assert self.popen is not None
        self.popen.send_signal(signal.SIGKILL)
        self.popen.wait(10)
        return self.popen.pid

    def stop(self) -> None:
        if self.popen is not None and self.popen.poll() is None:
            stop_process(self.popen)


def stop_process(popen: subprocess.Popen[bytes], wait_s: float = 60.0) -> int:
    """SIGTERM, up to `wait_s` to exit (`mapf up` stops its services in order), then SIGKILL."""
    with contextlib.suppress(ProcessLookupError):
        popen.send_signal(signal.SIGTERM)
    try:
        return popen.wait(wait_s)
    except subprocess.TimeoutExpired:
        popen.kill()
        return popen.wait(10)


def start_up(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    """`mapf up ARGS` as our child (SIGTERMed by the kernel if we die), output to `log`."""
    log.parent.mkdir(parents=True, exist_ok=True)
    return spawn_owned("mapf.cli", ["up", *args], log, {})


def service_pid(log_dir: Path, service_id: str, service: str) -> int | None:
    """The current pid of `service_id` from `mapf up`'s pids.json, if it runs that service now
    (a pid from a stale file may be gone, or reused by another process)."""
    try:
        pid = int(json.loads((log_dir / PIDS).read_text())[service_id])
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except (OSError, KeyError, ValueError):
        return None
    return pid if f"services.{service}".encode() in cmdline else None


def sigkill(pid: int) -> bool:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        return False
    return True
