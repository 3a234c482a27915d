"""The env worker's view of the agent workers: who is alive, their slot counts, body mapping."""

from __future__ import annotations

import logging

import numpy as np
import zenoh

from mapf.wire.codec import Rejections
from mapf.wire.keys import AGENT_WORKER, Keys
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.messages import MetricsMsg
from mapf.wire.pubsub import query
from services.common import SLOTS


class WorkerDirectory:
    """Live agent workers (liveliness) and their slot counts.

    A worker's slot count and team are asked once, by GET on its metrics key (every service
    answers that with its current counters): ids are hostname-pid, so a restarted worker is
    a new id.
    """

    def __init__(
        self, session: zenoh.Session, keys: Keys, rejections: Rejections, timeout_s: float
    ) -> None:
        self.session, self.keys, self.rejections = session, keys, rejections
        self.timeout_s = timeout_s
        self.watch = LivelinessWatcher(session, keys.service_alive(AGENT_WORKER))
        self.slots: dict[str, int] = {}
        self.team_of: dict[str, str] = {}  # a worker that does not say serves team "0"
        self.log = logging.getLogger("services.env_worker")

    def live(self) -> set[str]:
        return {k.rsplit("/", 1)[-1] for k in self.watch.members()}

    def ready(self) -> dict[str, int]:
        """{worker: slots} for every live worker whose slot count is known (asked if new)."""
        live = self.live()
        for w in sorted(live - set(self.slots)):
            msg = self._ask(w)
            if msg is not None:
                self.slots[w] = int(msg.counters[SLOTS])
                self.team_of[w] = msg.team or "0"
        return {w: self.slots[w] for w in sorted(live) if w in self.slots}

    def ready_by_team(self, teams: list[str]) -> dict[str, dict[str, int]]:
        """{team: {worker: slots}} over `teams`; workers of any other team are left out."""
        by_team: dict[str, dict[str, int]] = {t: {} for t in teams}
        for w, n in self.ready().items():
            if self.team_of[w] in by_team:
                by_team[self.team_of[w]][w] = n
        return by_team

    def _ask(self, worker: str) -> MetricsMsg | None:
        key = self.keys.metrics(AGENT_WORKER, worker)
        for r in query(self.session, key, timeout_s=self.timeout_s):
            if r.kind != "reply":
                continue
            msg = self.rejections.decode(MetricsMsg, r.key, r.payload)
            n = msg.counters.get(SLOTS) if msg is not None else None
            if isinstance(n, int) and n >= 1:
                return msg
        self.log.info("agent worker %s has not told its slot count yet", worker)
        return None

    def close(self) -> None:
        self.watch.close()


def assign_bodies(
    n_bodies: int, workers: dict[str, int], offset: int = 0
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, owner, slot): body i is driven by slot slot[i] of worker names[owner[i]].

    Round-robin over the team's live slots, interleaved across workers ((w1,0), (w2,0),
    (w1,1), …) so every worker gets bodies even when bodies are fewer than slots; `offset`
    rotates the start so that over episodes every slot drives bodies.
    """
    names = sorted(workers)
    entries = [
        (i, s) for s in range(max(workers.values(), default=0))
        for i, w in enumerate(names) if s < workers[w]
    ]
    if not entries:
        raise ValueError("assign_bodies: no live slots")
    table = np.array(entries, dtype=np.int64)
    pick = (np.arange(n_bodies, dtype=np.int64) + offset) % len(entries)
    return names, table[pick, 0], table[pick, 1]


def assign_team_bodies(
    body_team: np.ndarray, by_team: list[dict[str, int]], offsets: list[int]
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """`assign_bodies` per team: team t's bodies (body_team == t) go only to by_team[t]'s
    workers, so one team's observations and transitions never reach another's workers."""
    names: list[str] = []
    owner = np.zeros(body_team.shape[0], dtype=np.int64)
    slots = np.zeros(body_team.shape[0], dtype=np.int64)
    for t, (workers, offset) in enumerate(zip(by_team, offsets, strict=True)):  # over teams
        bodies = np.flatnonzero(body_team == t)
        if bodies.size == 0:
            continue
        team_names, team_owner, team_slots = assign_bodies(bodies.size, workers, offset)
        owner[bodies] = team_owner + len(names)
        slots[bodies] = team_slots
        names += team_names
    return names, owner, slots
