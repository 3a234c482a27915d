"""Every subscribed key of every service fed malformed payloads: rejected, counted, logged once."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgpack
import zenoh

from mapf.wire.codec import decode, encode
from mapf.wire.examples import examples
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, TARGET_AVERAGER, Keys
from mapf.wire.messages import ReplayInfo, TargetMsg
from mapf.wire.pubsub import Publishers, query, wait_matching
from tests.integration.services_helpers import Monitor, Services

Open = Callable[[], zenoh.Session]
LIMIT = 1 << 20  # MAPF_MAX_MESSAGE_BYTES for this test: 1.5 MiB is then oversized
EX = examples()


def _tamper(kind: str, edit: Callable[[dict[str, Any]], None]) -> bytes:
    body = msgpack.unpackb(encode(EX[kind]), raw=False)
    edit(body)
    return msgpack.packb(body, use_bin_type=True)


def _bad_shape(body: dict[str, Any]) -> None:
    for v in body.values():  # the first array field: shape no longer matches its bytes
        if isinstance(v, dict) and "shape" in v:
            v["shape"] = [s + 1 for s in v["shape"]]
            return
        if isinstance(v, dict):  # a nested batch
            return _bad_shape(v)
    body["verb"] = ["stop"]  # no arrays (ctl): a list where a literal belongs


def payloads(kind: str) -> dict[str, bytes]:
    """reason → payload, for a key that expects messages of `kind`."""
    good = encode(EX[kind])
    other = "metrics" if kind != "metrics" else "ctl"
    return {
        "truncated": good[: len(good) // 2],
        "garbage": b"\xc1\xc1 not msgpack",
        "wrong_types": _tamper(kind, lambda b: b.update(seq="seven")),
        "wrong_shapes": _tamper(kind, _bad_shape),
        "oversized": b"\x00" * (LIMIT + LIMIT // 2),
        "wrong_kind": encode(EX[other]),
    }


EXPECTED_REASON = {
    "truncated": "malformed", "garbage": "malformed", "wrong_types": "invalid",
    "wrong_shapes": "invalid", "oversized": "oversized", "wrong_kind": "wrong_kind",
}


def test_malformed_payloads_are_rejected_counted_and_logged_once(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    env = {"max_message_bytes": LIMIT}
    procs = {
        REPLAY: services.start("replay", "rep", **env),
        TARGET_AVERAGER: services.start("target_averager", "avg", **env),
        ENV_WORKER: services.start("env_worker", "env1", **env),
        AGENT_WORKER: services.start("agent_worker", "aw", target_wait_s=0, **env),
    }
    ids = {REPLAY: "rep", TARGET_AVERAGER: "avg", ENV_WORKER: "env1", AGENT_WORKER: "aw"}
    for service, sid in ids.items():
        monitor.wait_alive(service, sid)
    targets: list[tuple[str, str, list[str]]] = [  # key, kind, services that must reject
        (keys.replay_insert("0"), "transitions", [REPLAY]),
        (keys.weights("0", "evil"), "weights", [TARGET_AVERAGER]),
        (keys.act("env1", "evil"), "act", [ENV_WORKER]),
        (keys.obs("e1", "aw"), "obs", [AGENT_WORKER]),
        (keys.target("0"), "target", [AGENT_WORKER]),
        (keys.ctl("stop"), "ctl", list(ids)),
        (keys.ctl("checkpoint"), "ctl", list(ids)),
    ]
    pubs = Publishers(open_client())
    expected: dict[str, int] = dict.fromkeys(ids, 0)
    for key, kind, receivers in targets:
        assert wait_matching(pubs.get(key, block=True), 5)
        for payload in payloads(kind).values():
            for _ in range(2):  # the second of each must be counted but not logged
                pubs.put(key, payload, block=True)
        for service in receivers:
            expected[service] += 2 * len(EXPECTED_REASON)
    for service, sid in ids.items():
        monitor.wait_counter(service, sid, "rejected", expected[service])
        counters = monitor.counters(service, sid)
        assert counters["rejected"] == expected[service], counters
        assert counters["rejected.oversized"] > 0 and counters["rejected.malformed"] > 0
    s = open_client()  # everyone still up and serving
    for service, sid in ids.items():
        assert procs[service].popen.poll() is None, procs[service].output()
        assert keys.alive(service, sid) in monitor.alive.members()
    (info,) = query(s, keys.replay_info("0"), timeout_s=5)
    assert decode(ReplayInfo, info.payload).rejected == expected[REPLAY]
    (tgt,) = query(s, keys.target("0"), timeout_s=5)
    # env1 drives aw meanwhile, so real rounds may close; none may count the malformed sender.
    assert "evil" not in decode(TargetMsg, tgt.payload).contributors
    for service in ids:
        assert services.stop(procs[service]) == 0
        log = procs[service].output()
        for key, _, receivers in targets:
            if service in receivers:
                for reason in set(EXPECTED_REASON.values()):
                    assert log.count(f"rejected message on {key}: {reason}") == 1, (key, reason)
    pubs.close()
