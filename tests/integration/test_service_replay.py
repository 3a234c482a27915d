"""replay as a real process: inserts, sample/info queries, seq gaps, checkpoints and restarts."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable

import pytest
import zenoh

from mapf.wire.codec import decode
from mapf.wire.examples import transitions
from mapf.wire.keys import REPLAY, Keys
from mapf.wire.messages import CtlMsg, ReplayInfo, SampleReply
from mapf.wire.pubsub import Publishers, query, wait_matching
from mapf.wire.seq import Stamper
from tests.integration.services_helpers import Monitor, Services, wait_until

SPATIAL = (2, 3, 5, 5)  # the tiny preset: k = 2, one team
Open = Callable[[], zenoh.Session]


def info(s: zenoh.Session, keys: Keys) -> ReplayInfo | None:
    replies = query(s, keys.replay_info("0"), timeout_s=2)
    return decode(ReplayInfo, replies[0].payload) if replies else None


def sample(s: zenoh.Session, keys: Keys, n: int) -> SampleReply:
    (r,) = query(s, f"{keys.replay_sample('0')}?n={n}", timeout_s=2)
    assert r.kind == "reply", r.payload
    return decode(SampleReply, r.payload)


def wait_info(s: zenoh.Session, keys: Keys, pred: Callable[[ReplayInfo], bool]) -> ReplayInfo:
    return wait_until(lambda: (i := info(s, keys)) is not None and pred(i) and i, 30, "info")


def put(pubs: Publishers, keys: Keys, seqs: range, n: int = 32) -> None:
    for seq in seqs:
        pubs.publish(keys.replay_insert("0"), transitions(n, SPATIAL, seq=seq))


def test_inserts_samples_info_and_seq_gaps(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    proc = services.start("replay", "r1", min_size=100)
    monitor.wait_alive(REPLAY, "r1")
    s = open_client()
    first = wait_info(s, keys, lambda i: True)
    assert (first.size, first.inserts, first.capacity) == (0, 0, 20_000)
    assert tuple(first.spatial_shape) == SPATIAL and first.min_size_to_sample == 100
    early = sample(s, keys, 10)
    assert early.status == "not_yet" and early.reason == "below_min_size" and early.batch is None

    pubs = Publishers(s)
    assert wait_matching(pubs.get(keys.replay_insert("0"), block=True), 5)
    put(pubs, keys, range(5))
    wait_info(s, keys, lambda i: i.inserts == 160)
    ok = sample(s, keys, 64)
    assert ok.status == "ok" and ok.batch is not None and len(ok.batch) == 64
    assert tuple(ok.spatial_shape or ()) == SPATIAL

    (bad,) = query(s, f"{keys.replay_sample('0')}?n=zero", timeout_s=2)
    assert bad.kind == "error"
    put(pubs, keys, range(7, 8))  # seq 5 and 6 never sent: two messages lost
    got = wait_info(s, keys, lambda i: i.inserts == 192)
    assert got.seq_gaps == 2 and got.samples == 64
    assert monitor.wait_counter(REPLAY, "r1", "rejected.bad_query", 1) == 1
    t0 = time.monotonic()
    assert services.stop(proc) == 0
    assert time.monotonic() - t0 < 5
    pubs.close()


def test_restart_restores_the_checkpoint_and_counts_the_loss(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    ckpt = services.tmp / "replay-ckpt"
    env = {"checkpoint_dir": ckpt, "checkpoint_every_s": 0.5, "min_size": 10}
    proc = services.start("replay", "r1", **env)
    monitor.wait_alive(REPLAY, "r1")
    s = open_client()
    pubs = Publishers(s)
    assert wait_matching(pubs.get(keys.replay_insert("0"), block=True), 5)
    put(pubs, keys, range(4))
    wait_info(s, keys, lambda i: i.inserts == 128)
    before = monitor.counter(REPLAY, "r1", "checkpoints")
    monitor.wait_counter(REPLAY, "r1", "checkpoints", before + 2)  # one after the inserts

    # SIGKILL: what came after the last checkpoint is gone, and must show as seq gaps.
    services.stop(proc, signal.SIGKILL)
    monitor.wait_gone(REPLAY, "r1")
    put(pubs, keys, range(4, 6))  # sent while the replay is down: lost on the way
    services.start("replay", "r1", **env)
    monitor.wait_alive(REPLAY, "r1")
    restored = wait_info(s, keys, lambda i: True)
    assert restored.size == 128 and restored.inserts == 128
    put(pubs, keys, range(6, 7))
    after = wait_info(s, keys, lambda i: i.inserts == 160)
    assert after.seq_gaps == 2  # seq 4 and 5, counted against the restored baseline
    assert sample(s, keys, 16).status == "ok"

    # The operator's verbs: checkpoint now, then stop (a clean exit, as on SIGTERM).
    restarted = services.procs[-1]
    n = monitor.counter(REPLAY, "r1", "checkpoints")
    ctl = Stamper("operator")
    for verb in ("checkpoint", "stop"):
        assert wait_matching(pubs.get(keys.ctl(verb)), 5)
        pubs.publish(keys.ctl(verb), CtlMsg(**ctl.stamp(verb), verb=verb, reason="test"))
        if verb == "checkpoint":
            monitor.wait_counter(REPLAY, "r1", "checkpoints", n + 1)
    assert services.stop(restarted, sig=None) == 0
    pubs.close()


@pytest.mark.parametrize("spi", [2.0])
def test_rate_limiter_says_not_yet(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys, spi: float
) -> None:
    services.start("replay", "r1", min_size=32, samples_per_insert=spi, error_buffer=64)
    monitor.wait_alive(REPLAY, "r1")
    s = open_client()
    pubs = Publishers(s)
    assert wait_matching(pubs.get(keys.replay_insert("0"), block=True), 5)
    put(pubs, keys, range(2))
    wait_info(s, keys, lambda i: i.inserts == 64)
    assert sample(s, keys, 32).status == "ok"
    replies = [sample(s, keys, 32) for _ in range(8)]
    assert any(r.status == "not_yet" and r.reason == "rate_limited" for r in replies)
    pubs.close()
