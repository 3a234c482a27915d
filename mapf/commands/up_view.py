"""`mapf up --view`: the live web page (`mapf view`) as a child beside the embedded run."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mapf.commands.launcher import spawn_owned
from mapf.view.settings import DEFAULT_LISTEN, check_port, split_host_port
from mapf.wire.settings import SettingsError

VIEW_LOG = "view.log"
STOP_WAIT_S = 5.0


def add_argument(p: Any) -> None:
    p.add_argument("--view", nargs="?", const=DEFAULT_LISTEN, default=None, metavar="HOST:PORT",
                   help=f"serve the live web page (`mapf view`) beside the run, at HOST:PORT "
                        f"(default {DEFAULT_LISTEN})")


def check(listen: str | None) -> None:
    """A bad --view stops `mapf up` before anything starts."""
    if listen is not None:
        try:
            host, port = split_host_port(listen)
            check_port(host, port)
        except (ValueError, SettingsError) as e:
            raise ValueError(f"--view: {e}") from None


def start_view(listen: str, run_dir: Path, connect: str, run: str) -> Callable[[], None]:
    """Start `mapf view RUN_DIR --connect … --run …`; returns what stops it (SIGTERM, then KILL).

    A child process, not a thread: the page's work never competes with the monitor's loop
    for our GIL, and it dies with us (the launcher's parent-death signal).
    """
    log = run_dir / "logs" / VIEW_LOG
    log.parent.mkdir(parents=True, exist_ok=True)
    popen = spawn_owned("mapf.cli", ["view", str(run_dir), "--connect", connect, "--run", run,
                                     "--listen", listen], log, {})
    host, port = split_host_port(listen)
    print(f"mapf up: live view at http://{host}:{port}/ (log {log})", flush=True)

    def stop() -> None:
        if popen.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(popen.pid, signal.SIGTERM)
            deadline = time.monotonic() + STOP_WAIT_S
            while popen.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if popen.poll() is None:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(popen.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            popen.wait(5.0)

    return stop
