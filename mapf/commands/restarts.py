"""`mapf up --restart-failed`: a dead service started again after a backoff, each death recorded."""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mapf.commands.launcher import Child, Launcher
from mapf.wire.keys import ENV_WORKER

RESTARTS = "restarts.jsonl"  # in the log directory, one line per event
BAD_SETTINGS = 2  # the services' exit code for a bad MAPF_* value: it will not fix itself


@dataclass(frozen=True)
class RestartPolicy:
    """Off by default: then a dead service stops the run, as it always did."""

    enabled: bool = False
    max_restarts: int = 3  # more deaths than this within window_s is a crash loop: give up
    window_s: float = 120.0
    backoff_s: float = 1.0  # before the first restart, doubling with each recent death
    max_backoff_s: float = 10.0

    def __post_init__(self) -> None:
        if self.max_restarts < 1:
            raise ValueError(f"--max-restarts must be at least 1, got {self.max_restarts}")


def how_it_died(child: Child) -> str:
    rc = child.popen.returncode
    return f"was killed by {signal.Signals(-rc).name}" if rc < 0 else f"exited with code {rc}"


def describe_exit(child: Child) -> str:
    tail = "\n".join(f"    {line}" for line in child.tail(15).splitlines())
    return f"{child.name} {how_it_died(child)} (log {child.log}); last lines:\n{tail}"


def env_done(child: Child) -> bool:
    """An env worker that exited 0: done with its episodes, not a failure."""
    return child.spec.service == ENV_WORKER and child.popen.returncode == 0


@dataclass
class _Down:
    """One death: when it was seen, when the restart is due, and the new process once started."""

    child: Child
    died: float
    due: float
    n: int  # this service's restart number (1, 2, …)
    new: Child | None = None
    restarted: float = 0.0


@dataclass
class Restarter:
    """Called on every poll of `mapf up`'s loops; starts what is due, says when to give up.

    Each event is a line of logs/restarts.jsonl: `died` (service, pid, how, when, backoff),
    `restarted` (the new pid) and `back` (its liveliness token again: ready, seconds down).
    """

    launcher: Launcher
    policy: RestartPolicy
    clock: Callable[[], float] = time.monotonic
    wall: Callable[[], float] = time.time
    deaths: dict[str, list[float]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)  # restarts per service id
    _down: list[_Down] = field(default_factory=list)

    @property
    def record(self) -> Path:
        return self.launcher.log_dir / RESTARTS

    def check(self, alive_since: Mapping[str, float]) -> str | None:
        """A failure message when a dead child must stop the run; else restart what is due.

        `alive_since`: service id → when its liveliness token last appeared (Monitor).
        """
        now = self.clock()
        seen = {id(d.child) for d in self._down}
        for c in self.launcher.exited():
            if id(c) in seen or env_done(c):
                continue
            failure = self._on_death(c, now)
            if failure is not None:
                return failure
        for d in self._down:
            if d.new is None and now >= d.due:
                d.new, d.restarted = self.launcher.restart(d.child, how_it_died(d.child)), now
                self.counts[d.child.name] = d.n
                self._log("restarted", d.child, pid=d.new.popen.pid, after_s=now - d.died)
        for d in list(self._down):
            if d.new is None:
                continue
            # A token put after the restart is the new process's: the old one's vanished
            # (< 1 s after a kill) before the backoff ended.
            if alive_since.get(d.child.name, float("-inf")) > d.restarted:
                self._log("back", d.child, pid=d.new.popen.pid, down_s=self.clock() - d.died)
                self._down.remove(d)
            elif d.new.popen.poll() is not None:
                self._down.remove(d)  # the new one died too: counted as a death of its own
        return None

    def _on_death(self, c: Child, now: float) -> str | None:
        rc = c.popen.returncode
        if not self.policy.enabled or rc == 0 or rc == BAD_SETTINGS:
            return describe_exit(c)  # off, a clean exit nobody asked for, or a bad setting
        recent = [t for t in self.deaths.get(c.name, []) if now - t <= self.policy.window_s]
        if len(recent) >= self.policy.max_restarts:
            return (f"{describe_exit(c)}\n  it died {len(recent) + 1} times within "
                    f"{self.policy.window_s:.0f}s (--max-restarts {self.policy.max_restarts}): "
                    "a crash loop, giving up")
        self.deaths.setdefault(c.name, []).append(now)
        backoff = min(self.policy.backoff_s * 2 ** len(recent), self.policy.max_backoff_s)
        n = self.counts.get(c.name, 0) + 1
        self._down.append(_Down(c, now, now + backoff, n))
        self._log("died", c, pid=c.popen.pid, how=how_it_died(c), returncode=rc,
                  backoff_s=backoff, restart=n)
        print(f"mapf up: {c.name} {how_it_died(c)}; restart {n} in {backoff:.0f}s "
              f"(log {c.log})", flush=True)
        return None

    def _log(self, event: str, c: Child, **fields: Any) -> None:
        line = {"event": event, "id": c.name, "service": c.spec.service,
                "time": round(self.wall(), 3), **fields}
        with self.record.open("a") as fh:  # one short write per line: a reader sees whole lines
            fh.write(json.dumps(line, sort_keys=True) + "\n")

    def summary(self) -> dict[str, Any]:
        """For counters.json: restarts per service and any still down at the end."""
        return {"restarts": dict(self.counts),
                "down_at_end": sorted(d.child.name for d in self._down)}
