"""Training from the remote replay: one sample query always in flight, updates paid by env steps."""

from __future__ import annotations

import time
from collections import deque

from mapf.learn.replay import PackedBatch
from mapf.learn.team import SlotTeam
from mapf.wire.inflight import InFlightQuery
from mapf.wire.messages import SAMPLE_MAX_N, SampleReply
from mapf.wire.pubsub import Received
from services.common import Shell


class Trainer:
    """Asks `replay/<team>/sample?n=…` ahead of need and trains when a batch is in.

    One query fetches `batches_per_query` updates' worth (slots · batch each), trained one
    at a time. Each env step observed earns `updates_per_step` updates (as in LocalRunner);
    credit is capped so a worker that falls behind skips updates (counted) instead of piling
    them up.
    """

    def __init__(
        self, shell: Shell, team: SlotTeam, timeout_s: float, backoff_s: float,
        batches_per_query: int,
    ) -> None:
        self.shell, self.team = shell, team
        # Never more than the replay answers by default: a big team fetches one at a time.
        self.per_query = max(1, min(batches_per_query, SAMPLE_MAX_N // team.batch_transitions))
        self.want = self.per_query * team.batch_transitions
        key = shell.keys.replay_sample(shell.settings.team)
        self.selector = f"{key}?n={self.want}"
        self.fetch = InFlightQuery(shell.session, wake=shell.wake)
        self.timeout_s, self.backoff_s = timeout_s, backoff_s
        self.ready: deque[PackedBatch] = deque()
        self.shape: tuple[int, ...] = ()
        self.credit = 0.0
        self.cap = 2.0 * max(1.0, team.cfg.updates_per_step)
        self.retry_at = 0.0

    def earn(self) -> None:
        self.credit += self.team.cfg.updates_per_step
        if self.credit > self.cap:
            self.shell.counters.inc("updates_skipped", self.credit - self.cap)
            self.credit = self.cap

    @property
    def can_train(self) -> bool:
        return bool(self.ready) and self.credit >= 1.0

    def poll(self) -> None:
        """Collect a finished query, keep the next one in flight, train once if paid for."""
        replies = self.fetch.result()
        if replies is not None:
            self._collect(replies)
        if len(self.ready) <= 1:
            self._ask()  # the next batches travel while these train
        if self.can_train:
            self._train(self.ready.popleft())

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
            if len(msg.batch) == self.want:
                self.ready.extend(msg.batch.packed().split(self.per_query))
                self.shape = tuple(msg.spatial_shape)
                return
            self.shell.reject(self.selector, "wrong_batch_size", str(len(msg.batch)))
        else:
            self.shell.counters.inc(f"sample_not_yet.{msg.reason}")
            # Below the min size only more env steps help, as in LocalRunner's gate.
            self.credit = min(self.credit, 1.0)
        self.retry_at = time.monotonic() + self.backoff_s

    def _train(self, batch: PackedBatch) -> None:
        self.credit -= 1.0
        stats = self.team.train(batch.unpack(self.shape))
        self.shell.counters.inc("updates")
        for k in ("loss", "q_mean"):
            if k in stats:
                self.shell.counters.set(k, float(stats[k]))
