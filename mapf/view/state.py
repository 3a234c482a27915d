"""What the live page shows, as plain data: services, curves per team, the newest frame per env."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, TARGET_AVERAGER

MAX_POINTS = 20_000  # curve points kept (a tiny run logs about one episode a second)
GREW_S = 30.0  # a loss counter that grew this recently is highlighted
CURVES = ("completion", "reward_per_agent", "epsilon", "env_steps_per_s", "updates_per_s")
# What the page calls the headline counter of each service, besides the loss counters.
MAIN_COUNTER = {ENV_WORKER: "env_steps", AGENT_WORKER: "updates", "replay": "size",
                TARGET_AVERAGER: "rounds_closed"}
LOSS = ("drops", "rejected", "seq_gaps")


def _finite(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def loss_counters(counters: Mapping[str, int | float]) -> dict[str, int]:
    """drops (every queue_dropped.*), rejected and seq_gaps of one metrics message."""
    drops = sum(int(v) for k, v in counters.items() if k.startswith("queue_dropped."))
    return {"drops": drops, "rejected": int(counters.get("rejected", 0)),
            "seq_gaps": int(counters.get("seq_gaps", 0))}


def theta_version(service: str, counters: Mapping[str, int | float]) -> int | None:
    """θ⁻ version a service holds: agent workers' target_version, the averager's version."""
    name = {AGENT_WORKER: "target_version", TARGET_AVERAGER: "version"}.get(service)
    v = counters.get(name) if name else None
    return int(v) if isinstance(v, int | float) else None


@dataclass
class ServiceRow:
    """One service instance: up or gone (liveliness), its θ⁻ version and loss counters."""

    service: str
    id: str
    alive: bool = False
    changed_at: float = 0.0  # when it last came up or went
    version: int | None = None
    main: float | None = None
    loss: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LOSS, 0))
    grew_at: dict[str, float] = field(default_factory=dict)

    def as_json(self, now: float) -> dict[str, Any]:
        grew = sorted(k for k, t in self.grew_at.items() if now - t <= GREW_S)
        return {"service": self.service, "id": self.id, "alive": self.alive,
                "for_s": round(now - self.changed_at, 1), "version": self.version,
                "main": self.main, "main_name": MAIN_COUNTER.get(self.service),
                **self.loss, "grew": grew}


class ViewState:
    """Fed by the sources (live zenoh, a run directory); read by the web app.

    Curve points are one per episode (x = seconds of wall time). Live, env-steps/s is each
    env's global steps between its episode results; updates/s the agent workers' `updates`
    counters between their metrics messages (all workers of the run).
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.t0 = clock()
        self.run: str | None = None
        self.services: dict[tuple[str, str], ServiceRow] = {}
        self.points: list[dict[str, Any]] = []
        self.zero_shot: list[dict[str, Any]] = []
        self.dropped_points = 0  # points[0] is point number dropped_points overall
        self.frames: dict[str, dict[str, Any]] = {}  # env → the page's frame JSON
        self.frame_seq = 0  # bumped on every frame: clients send only what is new
        self.media: list[str] = []  # run-directory files (GIFs, plots), relative paths
        self._env_last: dict[str, tuple[float, int]] = {}  # env → (time, global step)
        self._env_rate: dict[str, float] = {}
        self._updates: dict[str, tuple[float, float]] = {}  # agent worker → (time, updates)
        self._update_rate: dict[str, float] = {}

    # ---- services --------------------------------------------------------------------------
    def row(self, service: str, id_: str) -> ServiceRow:
        r = self.services.get((service, id_))
        if r is None:
            r = self.services[(service, id_)] = ServiceRow(service, id_, changed_at=self.clock())
        return r

    def on_alive(self, service: str, id_: str, up: bool) -> None:
        r = self.row(service, id_)
        if r.alive != up:
            r.alive, r.changed_at = up, self.clock()

    def on_counters(self, service: str, id_: str, counters: Mapping[str, int | float]) -> None:
        now = self.clock()
        r = self.row(service, id_)
        r.version = theta_version(service, counters)
        main = MAIN_COUNTER.get(service)
        r.main = _finite(counters.get(main)) if main else None
        loss = loss_counters(counters)
        for k, v in loss.items():
            if v > r.loss.get(k, 0):
                r.grew_at[k] = now
        r.loss = loss
        if service == AGENT_WORKER and (u := _finite(counters.get("updates"))) is not None:
            last = self._updates.get(id_)
            if last is not None and now > last[0]:
                self._update_rate[id_] = max(u - last[1], 0.0) / (now - last[0])
            self._updates[id_] = (now, u)

    # ---- curves ----------------------------------------------------------------------------
    def updates_per_s(self) -> float:
        return sum(self._update_rate.values())

    def on_episode(self, result: Mapping[str, Any]) -> None:
        """A live episode result (an env worker's metrics): one point of its team's curves."""
        now = self.clock()
        env, team = str(result.get("env", "?")), str(result.get("team", "0"))
        step = int(result.get("global_step", 0) or 0)
        last = self._env_last.get(env)
        if last is not None and now > last[0] and step >= last[1]:
            self._env_rate[env] = (step - last[1]) / (now - last[0])
        self._env_last[env] = (now, step)
        self._add({
            "team": team, "wall_s": round(now - self.t0, 3), "env": env,
            "completion": _finite(result.get("completion")),
            "reward_per_agent": _finite(result.get("reward_per_agent")),
            "epsilon": _finite(result.get("epsilon")),
            "env_steps_per_s": self._env_rate.get(env),
            "updates_per_s": self.updates_per_s() if self._update_rate else None,
        })

    def add_records(self, records: Iterable[Mapping[str, Any]]) -> None:
        """metrics.jsonl records (`mapf up`, `train --local`): episodes and zero-shot probes."""
        for rec in records:
            wall = _finite(rec.get("wall_s"))
            zs = {k.split("/")[1]: v for k, v in rec.items()
                  if k.startswith("zero_shot/") and k.endswith("/completion")}
            if zs:
                for label, v in zs.items():
                    if (c := _finite(v)) is not None:
                        self.zero_shot.append({"label": label, "wall_s": wall, "completion": c,
                                               "env_steps": rec.get("env_steps")})
                continue
            if "completion" not in rec:
                continue
            self._add({"team": str(rec.get("team", "0")), "wall_s": wall,
                       "env": str(rec.get("env", "")),
                       **{k: _finite(rec.get(k)) for k in CURVES}})

    def _add(self, point: dict[str, Any]) -> None:
        self.points.append(point)
        if len(self.points) > MAX_POINTS:
            cut = len(self.points) - MAX_POINTS
            del self.points[:cut]
            self.dropped_points += cut

    def points_since(self, n: int) -> tuple[int, list[dict[str, Any]]]:
        """(number of the first point returned, points numbered n and later)."""
        start = max(n, self.dropped_points)
        return start, self.points[start - self.dropped_points:]

    # ---- frames ----------------------------------------------------------------------------
    def on_frame(self, frame: dict[str, Any]) -> None:
        self.frames[str(frame["env"])] = frame
        self.frame_seq += 1

    # ---- for the page ----------------------------------------------------------------------
    def services_json(self) -> list[dict[str, Any]]:
        now = self.clock()
        return [self.services[k].as_json(now) for k in sorted(self.services)]

    def update(self, points_from: int, zero_shot_from: int) -> dict[str, Any]:
        """One push to a page that has points up to `points_from`: services and new points."""
        first, pts = self.points_since(points_from)
        return {"type": "update", "run": self.run, "services": self.services_json(),
                "points_from": first, "points": pts,
                "zero_shot_from": zero_shot_from, "zero_shot": self.zero_shot[zero_shot_from:],
                "media": self.media}
