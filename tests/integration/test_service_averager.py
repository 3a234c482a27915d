"""target_averager as a real process, fed by two fake worker sessions of the test."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import zenoh

from mapf.learn.ensemble import init_flat
from mapf.learn.presets import get_preset
from mapf.learn.runner import net_spec
from mapf.wire.arrays import crc32
from mapf.wire.codec import decode
from mapf.wire.keys import AGENT_WORKER, TARGET_AVERAGER, Keys
from mapf.wire.liveliness import declare_alive
from mapf.wire.messages import TargetMsg, WeightsMsg, WireSpec
from mapf.wire.pubsub import BoundedSubscriber, Publishers, query, wait_matching
from mapf.wire.seq import Stamper
from tests.integration.services_helpers import Monitor, Services

Open = Callable[[], zenoh.Session]
SPEC = WireSpec.of(net_spec(get_preset("tiny")))


class FakeWorker:
    """A worker's presence, team membership and weights, without any network behind them."""

    def __init__(
        self, session: zenoh.Session, keys: Keys, name: str, slots: int, team: str = "0"
    ) -> None:
        self.key = keys.weights("0", name)
        self.token = declare_alive(session, keys.alive(AGENT_WORKER, name))
        self.member = declare_alive(session, keys.member(team, name))
        self.pubs = Publishers(session)
        self.stamper = Stamper(name)
        self.slots = slots
        self.rng = np.random.default_rng(slots)

    def leave(self) -> None:
        self.token.undeclare()
        self.member.undeclare()

    def send(self, rnd: int, spec: WireSpec = SPEC) -> np.ndarray:
        theta = self.rng.normal(size=spec.n_params).astype(np.float32)
        msg = WeightsMsg(
            **self.stamper.stamp(self.key), team="0", round=rnd, slot_count=self.slots,
            theta_sum=theta, spec=spec, checksum=crc32(theta),
        )
        assert wait_matching(self.pubs.get(self.key, block=True), 5)
        self.pubs.publish(self.key, msg)
        return theta


def next_target(sub: BoundedSubscriber, timeout_s: float = 10) -> TargetMsg:
    r = sub.get(timeout=timeout_s)
    assert r is not None, "no θ⁻ broadcast"
    return decode(TargetMsg, r.payload)


def test_rounds_membership_deadline_and_late_joiners(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    services.start("target_averager", "avg", round_deadline_s=6)
    monitor.wait_alive(TARGET_AVERAGER, "avg")
    s = open_client()
    (v0,) = query(s, keys.target("0"), timeout_s=5)
    first = decode(TargetMsg, v0.payload)  # before any round: the common initial weights
    assert first.version == 0 and first.contributors == []
    assert np.array_equal(first.theta, init_flat(net_spec(get_preset("tiny")), 0).numpy())

    sub = BoundedSubscriber(s, keys.target("0"), maxsize=16)
    w1, w2 = FakeWorker(open_client(), keys, "w1", 3), FakeWorker(open_client(), keys, "w2", 5)
    other = FakeWorker(open_client(), keys, "x1", 4, team="1")  # another team's: never waited for
    monitor.wait_alive(AGENT_WORKER, "w2")
    monitor.wait_alive(AGENT_WORKER, "x1")
    monitor.wait_counter(TARGET_AVERAGER, "avg", "live_workers", 2)
    a, b = w1.send(1), w2.send(1)
    t1 = next_target(sub, timeout_s=4.0)  # both members sent: no deadline wait
    assert t1.version == 1 and t1.contributors == ["w1", "w2"] and t1.slot_count == 8
    assert np.allclose(t1.theta, (a.astype(np.float64) + b) / 8, atol=1e-6)

    # A frozen worker (alive, silent) does not stall the round: the deadline closes it.
    w1.send(2)
    t2 = next_target(sub)
    assert t2.version == 2 and t2.contributors == ["w1"] and t2.slot_count == 3

    # A worker that leaves is not waited for; stale rounds and wrong specs are counted.
    w2.leave()
    monitor.wait_counter(TARGET_AVERAGER, "avg", "live_workers", 1)
    w2.send(1)  # stale
    w2.send(9, WireSpec(obs_dim=4, n_actions=5, hidden=(3,)))  # another network entirely
    c = w1.send(3)
    t3 = next_target(sub, timeout_s=4.0)  # no deadline wait: w1 is the only live worker
    assert t3.version == 3 and t3.contributors == ["w1"]
    assert np.allclose(t3.theta, c / 3, atol=1e-6)
    (late,) = query(s, keys.target("0"), timeout_s=5)
    assert decode(TargetMsg, late.payload).version == 3
    monitor.wait_counter(TARGET_AVERAGER, "avg", "stale_weights", 1)
    monitor.wait_counter(TARGET_AVERAGER, "avg", "rejected.wrong_spec", 1)
    assert monitor.counter(TARGET_AVERAGER, "avg", "rounds_by_deadline") == 1
    other.leave()
    sub.close()
