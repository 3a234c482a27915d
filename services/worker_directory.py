"""Live agent workers as every service sees them: liveliness, slot counts and teams."""

from __future__ import annotations

import logging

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
        self.log = logging.getLogger("services.worker_directory")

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
