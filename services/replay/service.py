"""replay: a team's central ReplayTable behind insert (put), sample and info (queryables)."""

from __future__ import annotations

import time

import zenoh

from mapf.learn.replay import ReplayTable
from mapf.learn.world_setup import feature_count, spatial_shape
from mapf.wire.codec import encode
from mapf.wire.messages import PackedArrays, ReplayInfo, SampleReply, TransitionsMsg
from services.common import Shell
from services.replay import checkpoint
from services.replay.settings import ReplaySettings

INSERTS_PER_PASS = 256  # bound one pass over the insert queue so queries are never starved


class ReplayService:
    """The main loop owns the table: inserts and queries are handled on one thread, in turn."""

    def __init__(self, s: ReplaySettings, shell: Shell) -> None:
        self.s, self.shell = s, shell
        self.cfg = s.train_config()
        self.team = s.team
        self.min_size = s.min_size or self.cfg.min_replay
        self.table = self._open_table()
        k = shell.keys
        self.sample_key, self.info_key = k.replay_sample(s.team), k.replay_info(s.team)
        self.inserts = shell.subscribe("insert", k.replay_insert(s.team), s.insert_queue)
        self.samples = shell.queryable("sample", self.sample_key)
        self.infos = shell.queryable("info", self.info_key)
        self.next_checkpoint = time.monotonic() + s.checkpoint_every_s
        shell.counters.zero(
            "transitions_inserted", "insert_refused", "sampled_batches", "checkpoints",
            "not_yet.below_min_size", "not_yet.rate_limited",
        )
        shell.add_gauges(lambda: {
            "size": self.table.size, "inserts": self.table.inserts,
            "samples": self.table.samples,
        })

    def _open_table(self) -> ReplayTable:
        shape = spatial_shape(self.cfg)
        if self.s.checkpoint_dir is not None:
            got = checkpoint.restore(self.s.checkpoint_dir, self.s.limiter())
            if got is not None:
                features = feature_count(self.cfg)
                if got.table.spatial_shape != shape or got.table.n_features != features:
                    raise SystemExit(f"{got.path}: observation shape differs from the preset's")
                self.shell.seqs.restore(got.seq_state)
                self.shell.log.info("restored %d transitions from %s", got.table.size, got.path)
                self.shell.counters.set("restored", got.table.size)
                return got.table
        capacity = self.s.capacity or self.cfg.replay_capacity
        return ReplayTable(capacity, shape, feature_count(self.cfg), seed=self.cfg.seed,
                           limiter=self.s.limiter())

    def run(self) -> int:
        self.shell.ready()
        while not self.shell.stopping:
            self.shell.wait(0.2)
            verbs = self.shell.poll_ctl()
            self.insert_queued()
            self.answer_queries()
            if "checkpoint" in verbs or time.monotonic() >= self.next_checkpoint:
                self.checkpoint()
        self.checkpoint()  # a clean stop loses nothing
        return 0

    # ---- insert ----------------------------------------------------------------------------
    def insert_queued(self) -> None:
        for r in self.inserts.drain(INSERTS_PER_PASS):
            msg = self.shell.decode(TransitionsMsg, r)
            if msg is not None:
                self.insert(r.key, msg)
        if self.inserts.queue.qsize():
            self.shell.wake.set()  # more left: come straight back after the queries

    def insert(self, key: str, msg: TransitionsMsg) -> None:
        n = len(msg.batch)
        if msg.team != self.team:
            return self.shell.reject(key, "wrong_team", f"team {msg.team!r}")
        if tuple(msg.spatial_shape) != self.table.spatial_shape or (
            msg.batch.features.shape[1] != self.table.n_features
        ):
            return self.shell.reject(key, "wrong_shape", f"spatial {list(msg.spatial_shape)}")
        if n == 0:
            return None
        if not self.table.can_insert(n):
            self.shell.counters.inc("insert_refused", n)
            return None
        self.table.insert_packed(msg.batch.packed())
        self.shell.counters.inc("transitions_inserted", n)
        return None

    # ---- queries ---------------------------------------------------------------------------
    def answer_queries(self) -> None:
        while (q := self.infos.get(timeout=0)) is not None:
            self._reply(q, self.info_key, encode(self.info()))
        while (q := self.samples.get(timeout=0)) is not None:
            n = _parse_n(q, self.s.max_sample)
            if n is None:
                self.shell.reject(self.sample_key, "bad_query", str(q.selector))
                q.reply_err(f"n must be an int in [1, {self.s.max_sample}]".encode())
                q.drop()
                continue
            self._reply(q, self.sample_key, encode(self.sample(n)))

    def _reply(self, q: zenoh.Query, key: str, payload: bytes) -> None:
        try:
            q.reply(key, payload)
        finally:
            q.drop()

    def sample(self, n: int) -> SampleReply:
        """A batch of n, or "not yet" with the reason: never makes the querier wait."""
        t = self.table
        stamp = self.shell.stamp(self.sample_key)
        if t.size < self.min_size:
            self.shell.counters.inc("not_yet.below_min_size")
            return SampleReply(**stamp, team=self.team, size=t.size, status="not_yet",
                               reason="below_min_size",
                               detail=f"size {t.size} < min {self.min_size}")
        if not t.can_sample(n):
            self.shell.counters.inc("not_yet.rate_limited")
            return SampleReply(**stamp, team=self.team, size=t.size, status="not_yet",
                               reason="rate_limited",
                               detail=f"inserts {t.inserts}, samples {t.samples}")
        batch = PackedArrays.of(t.sample_packed(n))
        self.shell.counters.inc("sampled_batches")
        return SampleReply.trusted(**stamp, team=self.team, size=t.size, status="ok",
                                   spatial_shape=t.spatial_shape, batch=batch)

    def info(self) -> ReplayInfo:
        t = self.table
        return ReplayInfo(
            **self.shell.stamp(self.info_key), team=self.team, size=t.size,
            capacity=t.capacity, inserts=t.inserts, samples=t.samples,
            samples_per_insert=t.limiter.samples_per_insert if t.limiter else None,
            min_size_to_sample=self.min_size, rejected=self.shell.rejections.total,
            seq_gaps=self.shell.seqs.gaps,
            insert_refused=int(self.shell.counters.get("insert_refused")),
            spatial_shape=t.spatial_shape, n_features=t.n_features,
        )

    # ---- checkpoints -----------------------------------------------------------------------
    def checkpoint(self) -> None:
        self.next_checkpoint = time.monotonic() + self.s.checkpoint_every_s
        if self.s.checkpoint_dir is None:
            return
        t0 = time.monotonic()
        path = checkpoint.save(self.s.checkpoint_dir, self.table, self.shell.seqs.state())
        self.shell.counters.inc("checkpoints")
        self.shell.counters.set("checkpoint_s", round(time.monotonic() - t0, 3))
        self.shell.log.info("checkpoint %s (%d transitions)", path.name, self.table.size)


def _parse_n(q: zenoh.Query, limit: int) -> int | None:
    raw = q.parameters.get("n")
    if raw is None or not raw.isdigit():
        return None
    n = int(raw)
    return n if 1 <= n <= limit else None


def run(settings: ReplaySettings, shell: Shell) -> int:
    return ReplayService(settings, shell).run()
