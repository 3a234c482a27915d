"""Wire over a real zenoh router: bounded-queue puts, BLOCK weights, liveliness, queries."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
import zenoh

from mapf.wire.codec import Rejections, decode, encode
from mapf.wire.examples import HEADER, transitions, weights
from mapf.wire.keys import AGENT_WORKER, Keys
from mapf.wire.liveliness import LivelinessWatcher, alive_now, declare_alive
from mapf.wire.messages import (
    ActMsg,
    CtlMsg,
    ObsMsg,
    SampleReply,
    TransitionsMsg,
    WeightsMsg,
    WireSpec,
)
from mapf.wire.pubsub import BoundedSubscriber, Publishers, QueryQueue, query, wait_matching
from mapf.wire.seq import SeqTracker, Stamp
from mapf.wire.session import Router, SessionError, free_tcp_endpoint, open_session
from mapf.wire.settings import ZenohSettings, zenoh_config
from tests.integration.services_helpers import wait_until

Open = Callable[[], zenoh.Session]


def test_transitions_arrive_through_the_bounded_queue(open_client: Open, keys: Keys) -> None:
    a, b = open_client(), open_client()
    key = keys.replay_insert("0")
    sub = BoundedSubscriber(b, key, maxsize=256)
    pubs = Publishers(a)
    assert wait_matching(pubs.get(key, block=True), 5)
    sent = [transitions(128, seq=i) for i in range(50)]
    for m in sent:
        pubs.publish(key, m)
    seqs, rej = SeqTracker(), Rejections()
    got: list[TransitionsMsg] = []
    while len(got) < len(sent):
        r = sub.get(timeout=5)
        assert r is not None, f"only {len(got)} of {len(sent)} arrived"
        assert r.key == key
        msg = rej.decode(TransitionsMsg, r.key, r.payload)
        assert msg is not None
        seqs.observe(msg.producer, msg.epoch, msg.seq, r.key)
        got.append(msg)
    assert [m.seq for m in got] == list(range(50))
    assert np.array_equal(got[7].batch.spatial, sent[7].batch.spatial)
    assert seqs.gaps == 0 and rej.total == 0 and sub.dropped == 0
    pubs.close()
    sub.close()


def test_large_weights_arrive_with_block(open_client: Open, keys: Keys) -> None:
    a, b = open_client(), open_client()
    key = keys.weights("0", "w1")
    spec = WireSpec(obs_dim=1000, n_actions=5, hidden=(512,))  # 515 k params: 2.06 MB
    msg = weights(spec, seed=3)
    payload = encode(msg)
    assert len(payload) >= 2_000_000
    sub = BoundedSubscriber(b, keys.team_weights("0"), maxsize=8)
    pubs = Publishers(a)
    assert wait_matching(pubs.get(key, block=WeightsMsg.BLOCK), 5)
    for _ in range(3):
        pubs.put(key, payload, block=True)
    for _ in range(3):
        r = sub.get(timeout=5)
        assert r is not None and r.key == key
        got = decode(WeightsMsg, r.payload)
        assert got.checksum == msg.checksum and got.round == msg.round
        assert np.array_equal(got.theta_sum, msg.theta_sum)
    pubs.close()
    sub.close()


def test_a_full_queue_drops_and_counts(open_client: Open, keys: Keys) -> None:
    a, b = open_client(), open_client()
    key = keys.ctl("stop")
    sub = BoundedSubscriber(b, keys.all_ctl(), maxsize=2)
    pubs = Publishers(a)
    assert wait_matching(pubs.get(key, block=True), 5)
    for i in range(40):  # BLOCK, so none is lost on the way: every drop is the queue's
        msg = CtlMsg(**Stamp(producer="p", epoch=1, seq=i), verb="stop")
        pubs.put(key, encode(msg), block=True)
    deadline = time.monotonic() + 5
    while sub.received < 40 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sub.received == 40
    assert sub.dropped == 38 and sub.queue.qsize() == 2
    assert [decode(CtlMsg, r.payload).seq for r in sub.drain()] == [0, 1]
    pubs.close()
    sub.close()


def test_wake_when_sleeps_through_all_but_the_last_owed_sample(
    open_client: Open, keys: Keys
) -> None:
    a, b = open_client(), open_client()
    key = keys.ctl("stop")
    wake = threading.Event()
    sub = BoundedSubscriber(b, keys.all_ctl(), maxsize=16, wake=wake)
    pubs = Publishers(a)
    assert wait_matching(pubs.get(key, block=True), 5)

    def send(seq: int) -> None:
        msg = CtlMsg(**Stamp(producer="p", epoch=1, seq=seq), verb="checkpoint")
        pubs.put(key, encode(msg), block=True)
        wait_until(lambda: sub.received == seq + 1, 5, f"sample {seq} received")

    assert not sub.wake_when(3)
    send(0)
    send(1)
    assert not wake.is_set() and sub.queue.qsize() == 2  # two of the three owed: asleep
    send(2)
    assert wake.wait(5)  # the third wakes the reader
    wake.clear()
    assert sub.wake_when(3) and sub.wake_when(1)  # already queued: the reader must not sleep
    assert len(sub.drain()) == 3
    send(3)  # owed one now: every sample wakes
    assert wake.wait(5)
    pubs.close()
    sub.close()


def test_liveliness_token_appears_and_disappears(open_client: Open, keys: Keys) -> None:
    # Generous bounds: on 2 loaded cores delivery can take seconds; the waits end early.
    watcher_session, worker = open_client(), open_client()
    watcher = LivelinessWatcher(watcher_session, keys.service_alive(AGENT_WORKER))
    key = keys.alive(AGENT_WORKER, "w1")
    token = declare_alive(worker, key)
    assert watcher.wait(lambda m: key in m, 15)
    assert key in alive_now(watcher_session, keys.all_alive(), timeout_s=5.0)
    token.undeclare()
    assert watcher.wait(lambda m: key not in m, 15)
    # A token of a session that closes (a process that exits) goes too.
    late = open_client()
    late_token = declare_alive(late, keys.alive(AGENT_WORKER, "w2"))  # dropping it undeclares
    assert watcher.wait(lambda m: keys.alive(AGENT_WORKER, "w2") in m, 15)
    late.close()
    assert watcher.wait(lambda m: not m, 15)
    del late_token
    events = watcher.poll()
    assert events == []  # all were consumed by wait()
    watcher.close()


def test_history_reports_tokens_already_alive(open_client: Open, keys: Keys) -> None:
    a, b = open_client(), open_client()
    token = declare_alive(a, keys.alive("replay", "r1"))
    time.sleep(0.2)
    watcher = LivelinessWatcher(b, keys.all_alive(), history=True)
    assert watcher.wait(lambda m: m == {keys.alive("replay", "r1")}, 5)
    token.undeclare()
    watcher.close()


def test_query_answered_by_a_worker_thread(open_client: Open, keys: Keys) -> None:
    server, client = open_client(), open_client()
    key = keys.replay_sample("0")
    qq = QueryQueue(server, key)
    stop = threading.Event()

    def serve() -> None:  # what the replay service's worker thread will do
        while not stop.is_set():
            q = qq.get(timeout=0.05)
            if q is None:
                continue
            n = int(q.parameters.get("n") or 0)
            if n > 100:
                reply = SampleReply(**HEADER, team="0", status="not_yet", reason="below_min_size")
            else:
                batch = transitions(n).batch
                reply = SampleReply(**HEADER, team="0", status="ok", size=n,
                                    spatial_shape=(2, 3, 9, 9), batch=batch)
            q.reply(key, encode(reply))
            q.drop()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        time.sleep(0.2)  # let the queryable declaration reach the router
        replies = query(client, f"{key}?n=16", timeout_s=5)
        assert len(replies) == 1 and replies[0].kind == "reply"
        ok = decode(SampleReply, replies[0].payload)
        assert ok.status == "ok" and ok.batch is not None and len(ok.batch) == 16
        (late,) = query(client, f"{key}?n=1000", timeout_s=5)
        assert decode(SampleReply, late.payload).reason == "below_min_size"
    finally:
        stop.set()
        t.join(2)
        qq.close()


def test_open_session_retries_until_the_router_is_up() -> None:
    ep = free_tcp_endpoint()
    routers: list[Router] = []
    timer = threading.Timer(0.5, lambda: routers.append(Router(ep)))
    timer.start()
    try:
        t0 = time.monotonic()
        s = open_session(ZenohSettings(mode="client", connect=[ep]), timeout_s=10)
        assert time.monotonic() - t0 >= 0.4
        s.close()
    finally:
        timer.join()
        for r in routers:
            r.close()


def test_open_session_gives_up_with_a_clear_error() -> None:
    ep = free_tcp_endpoint()
    with pytest.raises(SessionError, match="zenoh.open failed"):
        open_session(ZenohSettings(mode="client", connect=[ep]), timeout_s=0.3)


def _congested_client(endpoint: str) -> zenoh.Session:
    """A client whose data queue is one batch that drops at once: congestion made likely."""
    conf = zenoh_config(ZenohSettings(mode="client", connect=[endpoint]))
    conf.insert_json5("transport/link/tx/queue/size/data", "1")
    conf.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop", "1")
    return open_session(conf, timeout_s=5)


def test_urgent_puts_never_queue_behind_a_large_block_put(
    router_endpoint: str, open_client: Open, keys: Keys
) -> None:
    """Obs/act (URGENT) after weights (BLOCK): the CI lost an act this way over TLS."""
    assert ObsMsg.URGENT and ActMsg.URGENT and not WeightsMsg.URGENT and WeightsMsg.BLOCK
    a, b = _congested_client(router_endpoint), open_client()
    big, data, urgent = keys.weights("0", "w1"), keys.act("e1", "w1"), keys.act("e2", "w1")
    subs = {k: BoundedSubscriber(b, k, maxsize=100_000) for k in (big, data, urgent)}
    pubs = Publishers(a)
    try:
        for k, block, fast in ((big, True, False), (data, False, False), (urgent, False, True)):
            assert wait_matching(pubs.get(k, block, fast), 5)
        lost = {data: 0, urgent: 0}
        # The default-priority puts are the control: they show the queue was congested.
        # Their loss is likely, not certain, so up to 3 tries; urgent ones must never go.
        for attempt in range(1, 4):
            for _ in range(100):
                pubs.get(big, block=True).put(bytes(1 << 20))
                for _ in range(10):
                    pubs.get(data).put(b"d" * 200)
                    pubs.get(urgent, urgent=True).put(b"u" * 200)
            sent = 100 * attempt
            wait_until(lambda: subs[big].received >= sent, 20, "the large puts")  # noqa: B023
            time.sleep(0.5)
            got = {k: len(subs[k].drain()) for k in (data, urgent)}
            subs[big].drain()
            for k in lost:
                lost[k] += 1000 - got[k]
            if lost[data]:
                break
        assert lost[urgent] == 0, lost
        assert lost[data] > 0, "no default-priority put was lost: the queue never congested"
    finally:
        pubs.close()
        for s in subs.values():
            s.close()
        a.close()
