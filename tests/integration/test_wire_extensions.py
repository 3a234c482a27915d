"""The wire helpers the services added: wake events, in-flight queries, seq baselines, errors."""

from __future__ import annotations

import threading
from collections.abc import Callable

import pytest
import zenoh

from mapf.wire.inflight import InFlightQuery
from mapf.wire.keys import Keys
from mapf.wire.pubsub import BoundedSubscriber, Publishers, QueryQueue, wait_matching
from mapf.wire.seq import SeqTracker
from mapf.wire.settings import ServiceSettings, SettingsError, load_settings

Open = Callable[[], zenoh.Session]


def test_one_event_wakes_for_samples_and_queries(open_client: Open, keys: Keys) -> None:
    a, b = open_client(), open_client()
    wake = threading.Event()
    sub = BoundedSubscriber(b, keys.ctl("stop"), maxsize=4, wake=wake)
    qq = QueryQueue(b, keys.replay_info("0"), maxsize=1, wake=wake)
    pubs = Publishers(a)
    assert wait_matching(pubs.get(keys.ctl("stop")), 5)
    # Matching can be reported a moment before the route carries data (a lost first put in
    # CI): what this test checks is the wake, so put until one arrives.
    for _ in range(10):
        pubs.put(keys.ctl("stop"), b"x", block=True)
        if wake.wait(0.5):
            break
    assert wake.is_set() and sub.get(timeout=1) is not None
    wake.clear()
    fetch = InFlightQuery(a)
    fetch.start(keys.replay_info("0"), timeout_s=0.5)
    assert wake.wait(5) and qq.received == 1
    q = qq.get(timeout=1)
    assert q is not None
    q.reply(keys.replay_info("0"), b"info")
    q.drop()
    assert [r.payload for r in fetch.wait(5) or []] == [b"info"]
    sub.close()
    qq.close()
    pubs.close()


def test_in_flight_query_finishes_without_replies(open_client: Open, keys: Keys) -> None:
    wake = threading.Event()
    fetch = InFlightQuery(open_client(), wake=wake)
    assert fetch.result() is None and not fetch.busy
    fetch.start(keys.replay_sample("nobody"), timeout_s=0.5)
    assert fetch.busy
    with pytest.raises(RuntimeError, match="already in flight"):
        fetch.start(keys.replay_sample("nobody"))
    assert wake.wait(5)
    assert fetch.result() == [] and not fetch.busy and fetch.started == 1


def test_seq_baselines_survive_a_restart() -> None:
    before = SeqTracker()
    before.observe("w1", 5, 0, "k")
    before.observe("w1", 5, 3, "k")
    after = SeqTracker()
    after.restore(before.state())
    assert after.observe("w1", 5, 9, "k") == 5 and after.gaps == 5
    assert after.observe("w2", 1, 7, "k") == 0  # a producer never seen: its first is the base


def test_unparseable_json_names_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPF_ZENOH", "{not json")
    with pytest.raises(SettingsError, match="MAPF_ZENOH: "):
        load_settings(ServiceSettings)
