"""`mapf up`'s local service processes: start with logs, stop (TERM, then KILL), no orphans."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mapf

# The source tree holding `mapf` also holds `services`: children run the same code as we do.
SOURCE_ROOT = Path(mapf.__file__).resolve().parents[1]
PARENT_VAR = "_MAPF_UP_PARENT"  # not MAPF_: it is ours, no service setting
STOP_WAIT_S = 5.0

# Runs in the child before it becomes `python -m services.<name>`: ask the kernel to SIGTERM it
# when `mapf up` dies, even by SIGKILL (PR_SET_PDEATHSIG survives execve). If the parent is
# already gone (it died between fork and prctl), exit at once instead of running unowned.
_BOOT = """\
import ctypes, os, signal, sys
try:
    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
except (OSError, AttributeError):
    pass  # not Linux: the process group and the supervisor's finally still apply
if os.getppid() != int(os.environ.get("_MAPF_UP_PARENT", "0")):
    sys.exit(70)
os.execv(sys.executable, [sys.executable, "-m", sys.argv[1]])
"""


@dataclass(frozen=True)
class ServiceSpec:
    """One process to start: `python -m services.<service>` with its MAPF_* environment."""

    service: str  # replay | target_averager | agent_worker | env_worker
    id: str  # its MAPF_SERVICE_ID, also the log file's name
    env: Mapping[str, str] = field(default_factory=dict)


@dataclass
class Child:
    spec: ServiceSpec
    popen: subprocess.Popen[bytes]
    log: Path
    started: float

    @property
    def name(self) -> str:
        return self.spec.id

    def tail(self, lines: int = 20) -> str:
        """The last lines of its output (stderr and stdout share the log)."""
        try:
            text = self.log.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.rstrip().splitlines()[-lines:])


def child_environment(extra: Mapping[str, str]) -> dict[str, str]:
    """Our environment (user MAPF_* tweaks included) with `extra` on top and our tree importable."""
    env = dict(os.environ)
    env.update(extra)
    path = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(SOURCE_ROOT), path) if p)
    env["PYTHONUNBUFFERED"] = "1"  # log lines reach the file as they happen
    env[PARENT_VAR] = str(os.getpid())
    return env


class Launcher:
    """Owns the children: each in its own process group, output in logs/<id>.log."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.children: list[Child] = []
        self.killed: list[str] = []  # children that needed SIGKILL

    def start(self, spec: ServiceSpec) -> Child:
        log = self.log_dir / f"{spec.id}.log"
        with log.open("ab") as fh:
            popen = subprocess.Popen(
                [sys.executable, "-c", _BOOT, f"services.{spec.service}"],
                env=child_environment(spec.env), stdin=subprocess.DEVNULL, stdout=fh,
                stderr=subprocess.STDOUT,
                # Own group: a terminal Ctrl-C reaches only us, and we stop them in order.
                process_group=0,
            )
        child = Child(spec, popen, log, time.monotonic())
        self.children.append(child)
        self._write_pids()
        return child

    def _write_pids(self) -> None:
        pids = {"mapf_up": os.getpid(), **{c.name: c.popen.pid for c in self.children}}
        (self.log_dir / "pids.json").write_text(json.dumps(pids, indent=2))

    def exited(self) -> list[Child]:
        """Children that have exited (returncode set)."""
        return [c for c in self.children if c.popen.poll() is not None]

    def running(self) -> list[Child]:
        return [c for c in self.children if c.popen.poll() is None]

    def stop_all(self, wait_s: float = STOP_WAIT_S) -> dict[str, int]:
        """SIGTERM every running child's group, wait up to `wait_s` in all, SIGKILL the rest.

        Returns {name: returncode}; `killed` names those that needed SIGKILL. Safe to call
        twice and from a finally.
        """
        for c in self.running():
            _signal_group(c.popen, signal.SIGTERM)
        deadline = time.monotonic() + wait_s
        for c in self.children:
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.popen.wait(max(deadline - time.monotonic(), 0.0))
        for c in self.running():
            self.killed.append(c.name)
            _signal_group(c.popen, signal.SIGKILL)  # the whole group: grandchildren too
        for c in self.children:
            try:
                c.popen.wait(5.0)
            except subprocess.TimeoutExpired:  # unkillable (D state): report, never hang
                print(f"mapf up: {c.name} (pid {c.popen.pid}) did not die", file=sys.stderr)
        return {c.name: c.popen.returncode for c in self.children}


def _signal_group(popen: subprocess.Popen[bytes], sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(popen.pid, sig)  # process_group=0 made pgid == pid
