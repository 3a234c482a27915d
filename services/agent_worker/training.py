"""Training from the remote replay: one sample query always in flight, updates paid by env steps."""

from __future__ import annotations

import time

from mapf.learn.team import SlotTeam
from mapf.wire.inflight import InFlightQuery
from mapf.wire.messages import PackedArrays, SampleReply
from mapf.wire.session import Received
from services.common import Shell


class Trainer:
    """Asks `replay/<team>/sample?n=slots·batch` ahead of need and trains when a batch is in.

    Each env step observed earns `updates_per_step` updates (as in LocalRunner); credit is
    capped so a worker that falls behind skips updates (counted) instead of piling them up.
    """

    def __init__(
        self, shell: Shell, team: SlotTeam, timeout_s: float, backoff_s: float
    ) -> None:
        self.shell, self.team = shell, team
        key = shell.keys.replay_sample(shell.settings.team)
        self.selector = f"{key}?n={team.batch_transitions}"
        self.fetch = InFlightQuery(shell.session, wake=shell.wake)
        self.timeout_s, self.backoff_s = timeout_s, backoff_s
        self.ready: PackedArrays | None = None
        self.shape: tuple[int, ...] = ()
        self.credit = 0.0
        self.cap = 2.0 * max(1.0, team.cfg.updates_per_step)
        self.retry_at = 0.0
        self.last: dict[str, float] = {}

    def earn(self) -> None:
        self.credit += self.team.cfg.updates_per_step
        if self.credit > self.cap:
            self.shell.counters.inc("updates_skipped", self.credit - self.cap)
            self.credit = self.cap

    @property
    def can_train(self) -> bool:
        return self.ready is not None and self.credit >= 1.0

    def poll(self) -> None:
        """Collect a finished query, keep the next one in flight, train once if paid for."""
        replies = self.fetch.result()
        if replies is not None:
            self._collect(replies)
        if self.can_train:
            batch, self.ready = self.ready, None
            self._ask()  # the next batch travels while this one trains
            assert batch is not None
            self._train(batch)
        elif self.ready is None:
            self._ask()

    def _ask(self) -> None:
        if not self.fetch.busy and time.monotonic() >= self.retry_at:
            self.fetch.start(self.selector, timeout_s=self.timeout_s)

    def _collect(self, replies: list[Received]) -> None:
        msg = None
        for r in replies:
            if r.kind == "reply":
                msg = self.shell.decode(SampleReply, r, track_seq=False)
        if msg is None:
            self.shell.counters.inc("sample_no_reply")
        elif msg.status == "ok" and msg.batch is not None and msg.spatial_shape is not None:
            if len(msg.batch) == self.team.batch_transitions:
                self.ready, self.shape = msg.batch, tuple(msg.spatial_shape)
                return
            self.shell.reject(self.selector, "wrong_batch_size", str(len(msg.batch)))
        else:
            self.shell.counters.inc(f"sample_not_yet.{msg.reason}")
            # Below the min size only more env steps help, as in LocalRunner's gate.
            self.credit = min(self.credit, 1.0)
        self.retry_at = time.monotonic() + self.backoff_s

    def _train(self, batch: PackedArrays) -> None:
        self.credit -= 1.0
        stats = self.team.train(batch.packed().unpack(self.shape))
        self.shell.counters.inc("updates")
        for k in ("loss", "q_mean"):
            if k in stats:
                self.shell.counters.set(k, float(stats[k]))
