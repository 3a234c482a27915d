"""`mapf up --view`: the live web page (`mapf view`) as a child beside the embedded run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from mapf.commands.launcher import spawn_owned, stop_group
from mapf.view.settings import DEFAULT_LISTEN, check_port, split_host_port
from mapf.wire.settings import SettingsError

VIEW_LOG = "view.log"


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


def start_view(listen: str, run_dir: Path, connect: str, run: str) -> Callable[[], object]:
    """Start `mapf view RUN_DIR --connect … --run …`; returns what stops it
    (`launcher.stop_group`: SIGTERM, then SIGKILL).

    A child process, not a thread: the page's work never competes with the monitor's loop
    for our GIL, and it dies with us (the launcher's parent-death signal).
    """
    log = run_dir / "logs" / VIEW_LOG
    log.parent.mkdir(parents=True, exist_ok=True)
    popen = spawn_owned("mapf.cli", ["view", str(run_dir), "--connect", connect, "--run", run,
                                     "--listen", listen], log, {})
    host, port = split_host_port(listen)
    print(f"mapf up: live view at http://{host}:{port}/ (log {log})", flush=True)
    return lambda: stop_group(popen)
