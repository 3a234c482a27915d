"""`mapf up`'s local service processes: start with logs, stop (TERM, then KILL), no orphans."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mapf
from mapf.rundir import write_json_atomic

# The source tree holding `mapf` also holds `services`: children run the same code as we do.
SOURCE_ROOT = Path(mapf.__file__).resolve().parents[1]
PARENT_VAR = "_MAPF_UP_PARENT"  # not MAPF_: it is ours, no service setting
STOP_WAIT_S = 5.0
PIDS = "pids.json"  # in the log directory: every child's current pid, rewritten on a restart

# Runs in the child before it becomes `python -m <module> [args]` (services.<name>, or
# `mapf.cli router|up` under `mapf chaos`): ask the kernel to SIGTERM it when its parent dies,
# even by SIGKILL (PR_SET_PDEATHSIG survives execve). If the parent is already gone (it died
# between fork and prctl), exit at once instead of running unowned.
_BOOT = """\
import ctypes, os, signal, sys
try:
    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
except (OSError, AttributeError):
    pass  # not Linux: the process group and the supervisor's finally still apply
if os.getppid() != int(os.environ.get("_MAPF_UP_PARENT", "0")):
    sys.exit(70)
os.execv(sys.executable, [sys.executable, "-m", *sys.argv[1:]])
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


def spawn_owned(
    module: str, args: Sequence[str], log: Path, env: Mapping[str, str]
) -> subprocess.Popen[bytes]:
    """`python -m module args` in its own process group, output appended to `log`, SIGTERMed
    by the kernel if we die."""
    with log.open("ab") as fh:
        return subprocess.Popen(
            [sys.executable, "-c", _BOOT, module, *args], env=child_environment(env),
            stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT,
            # Own group: a terminal Ctrl-C reaches only us, and we stop them in order.
            process_group=0,
        )


class Launcher:
    """Owns the children: each in its own process group, output in logs/<id>.log."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.children: list[Child] = []
        self.killed: list[str] = []  # children that needed SIGKILL

    def start(self, spec: ServiceSpec) -> Child:
        child = self._spawn(spec)
        self.children.append(child)
        self._write_pids()
        return child

    def restart(self, old: Child, why: str) -> Child:
        """The same spec again in `old`'s place (its log goes on, a marker line first)."""
        with old.log.open("a") as fh:
            fh.write(f"---- mapf up: {old.name} (pid {old.popen.pid}) {why}; restarted ----\n")
        child = self._spawn(old.spec)
        self.children[self.children.index(old)] = child
        self._write_pids()
        return child

    def _spawn(self, spec: ServiceSpec) -> Child:
        log = self.log_dir / f"{spec.id}.log"
        popen = spawn_owned(f"services.{spec.service}", [], log, spec.env)
        return Child(spec, popen, log, time.monotonic())

    def _write_pids(self) -> None:
        # Read while we run (`mapf chaos` picks its targets here): never half a file.
        pids = {"mapf_up": os.getpid(), **{c.name: c.popen.pid for c in self.children}}
        write_json_atomic(self.log_dir / PIDS, pids)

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


def stop_group(popen: subprocess.Popen[bytes], wait_s: float = STOP_WAIT_S) -> int | None:
    """One child as `Launcher.stop_all` stops each: SIGTERM its group, up to `wait_s` to
    exit, then SIGKILL the group; its return code (None if it would not die)."""
    if popen.poll() is None:
        _signal_group(popen, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            popen.wait(wait_s)
        if popen.poll() is None:
            _signal_group(popen, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        popen.wait(5.0)
    return popen.returncode


def _signal_group(popen: subprocess.Popen[bytes], sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(popen.pid, sig)  # process_group=0 made pgid == pid
