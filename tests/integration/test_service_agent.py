"""agent_worker as a real process, with the test acting as env, replay and averager."""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import zenoh

from mapf.learn.ensemble import init_flat
from mapf.learn.inputs import pack_spatial
from mapf.learn.presets import get_preset
from mapf.learn.runner import net_spec
from mapf.wire.arrays import crc32
from mapf.wire.codec import decode, encode
from mapf.wire.examples import packed_arrays
from mapf.wire.keys import AGENT_WORKER, Keys
from mapf.wire.messages import (
    ActMsg,
    MetricsMsg,
    ObsMsg,
    SampleReply,
    TargetMsg,
    TransitionsMsg,
    WeightsMsg,
    WireSpec,
)
from mapf.wire.pubsub import BoundedSubscriber, Publishers, query, wait_matching
from mapf.wire.seq import Stamper
from mapf.world.grid import N_FEATURES
from tests.integration.fakes import Serving, sample_answer
from tests.integration.services_helpers import Monitor, Services

Open = Callable[[], zenoh.Session]
SPATIAL = (2, 3, 5, 5)
SPEC = net_spec(get_preset("tiny"))
STAMP = Stamper("test")


class FakeEnv:
    """Sends ObsMsgs to worker `aw` and reads what comes back on act and replay keys."""

    def __init__(self, s: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self.pubs = Publishers(s)
        self.acts = BoundedSubscriber(s, keys.act("e1", "aw"))
        self.inserts = BoundedSubscriber(s, keys.replay_insert("0"))
        self.weights = BoundedSubscriber(s, keys.team_weights("0"))
        self.rng = np.random.default_rng(5)

    def send(self, step: int, g: int, bodies: list[int], slots: list[int], dones: list[bool],
             rewards: list[float] | None = None, final: bool = False,
             epsilon: float = 0.0) -> ObsMsg:
        n = len(bodies)
        key = self.keys.obs("e1", "aw")
        msg = ObsMsg(
            **STAMP.stamp(key), run=self.keys.run, env="e1", episode=0, step=step,
            global_step=g, epsilon=epsilon, body_ids=np.array(bodies, np.int64),
            slots=np.array(slots, np.int64),
            obs=pack_spatial(self.rng.random((n, *SPATIAL)) < 0.3), spatial_shape=SPATIAL,
            features=self.rng.random((n, N_FEATURES), dtype=np.float32),
            rewards=np.array(rewards or [0.0] * n, np.float32), dones=np.array(dones, bool),
            episode_done=final,
        )
        assert wait_matching(self.pubs.get(key), 5)
        self.pubs.publish(key, msg)
        return msg

    def send_again(self, msg: ObsMsg) -> None:
        """`msg` once more, freshly stamped: what the env does when actions are late."""
        key = self.keys.obs("e1", "aw")
        self.pubs.publish(key, msg.model_copy(update=dict(STAMP.stamp(key))))

    def act(self) -> ActMsg:
        r = self.acts.get(timeout=10)
        assert r is not None, "no actions"
        return decode(ActMsg, r.payload)

    def transitions(self) -> TransitionsMsg:
        r = self.inserts.get(timeout=10)
        assert r is not None, "no transitions"
        return decode(TransitionsMsg, r.payload)


def target(theta: np.ndarray, version: int) -> TargetMsg:
    return TargetMsg(**STAMP.stamp("t"), team="0", version=version, theta=theta,
                     spec=WireSpec.of(SPEC), checksum=crc32(theta), contributors=["x"],
                     slot_count=2)


def test_act_push_train_and_rounds(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    s = open_client()
    theta = (init_flat(SPEC, 0).numpy() + 0.01).astype(np.float32)
    averager = Serving(s, keys.target("0"), lambda q: encode(target(theta, 3)))
    env = FakeEnv(s, keys)
    services.start(
        "agent_worker", "aw", slots=2, push_every=1,
        preset_overrides=json.dumps({"target_every": 5}),
    )
    monitor.wait_alive(AGENT_WORKER, "aw")
    (info,) = query(s, keys.metrics(AGENT_WORKER, "aw"), timeout_s=5)  # how the env asks
    assert decode(MetricsMsg, info.payload).counters["slots"] == 2

    o0 = env.send(0, 15, [0, 1, 2], [0, 1, 0], [False] * 3)
    a0 = env.act()
    assert (a0.step, a0.body_ids.tolist()) == (0, [0, 1, 2])
    o1 = env.send(1, 16, [0, 1, 2], [0, 1, 0], [False, False, True], [-0.05, -0.05, 10.0])
    t1 = env.transitions()
    assert (t1.step, len(t1.batch)) == (1, 3)
    assert np.array_equal(t1.batch.spatial, o0.obs) and np.array_equal(t1.batch.actions,
                                                                      a0.actions)
    assert np.array_equal(t1.batch.next_spatial, o1.obs)
    assert t1.batch.dones.tolist() == [False, False, True]
    assert np.allclose(t1.batch.rewards, [-0.05, -0.05, 10.0])
    a1 = env.act()
    assert a1.body_ids.tolist() == [0, 1]  # the done body no longer acts

    # Round 4 begins at global step 20: Σθ of 2 slots that all started from the fetched θ⁻.
    env.send(2, 20, [0, 1], [0, 1], [False, False])
    r = env.weights.get(timeout=10)
    assert r is not None
    w = decode(WeightsMsg, r.payload)
    assert (w.round, w.slot_count) == (4, 2)
    assert np.allclose(w.theta_sum, 2 * theta, atol=1e-6)  # no update yet: no replay answered
    env.act()

    # A newer θ⁻ broadcast is taken; a lost step discards the held transitions.
    pubs = Publishers(s)
    assert wait_matching(pubs.get(keys.target("0"), block=True), 5)
    pubs.publish(keys.target("0"), target(theta, 5))
    monitor.wait_counter(AGENT_WORKER, "aw", "target_version", 5)
    env.send(4, 22, [0, 1], [0, 1], [False, False])
    env.act()
    monitor.wait_counter(AGENT_WORKER, "aw", "transitions_discarded", 2)

    # With a replay answering, each env step pays for one update of both slots.
    asked: list[int] = []

    def batch_for(n: int) -> SampleReply:
        asked.append(n)
        return SampleReply(**STAMP.stamp("s"), team="0", status="ok", size=n,
                           spatial_shape=SPATIAL, batch=packed_arrays(n, SPATIAL))

    replay = Serving(s, keys.replay_sample("0"), sample_answer(batch_for))
    for step in range(5, 12):
        env.send(step, 18 + step, [0, 1], [0, 1], [False, False])
        env.act()
    monitor.wait_counter(AGENT_WORKER, "aw", "updates", 1)
    # One query fetches eight updates' worth (MAPF_BATCHES_PER_QUERY=8) of 2 slots × batch.
    assert asked and set(asked) == {8 * 2 * get_preset("tiny").batch_size}
    env.send(12, 30, [0, 1], [0, 1], [True, True], [10.0, 10.0], final=True)
    steps = [env.transitions().step for _ in range(9)]
    assert steps == [2, 5, 6, 7, 8, 9, 10, 11, 12]  # none for step 4: step 3 never came
    assert env.acts.get(timeout=0.5) is None  # nothing to do after the episode's end
    for x in (replay, averager):
        x.close()


def test_transitions_go_every_few_steps_and_at_the_episode_end(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    """MAPF_PUSH_EVERY=3: steps 1–3 in one message, in order; the end flushes 4–5 early."""
    s = open_client()
    env = FakeEnv(s, keys)
    proc = services.start("agent_worker", "aw", slots=2, push_every=3, target_wait_s=0)
    monitor.wait_alive(AGENT_WORKER, "aw")
    sent = [env.send(0, 0, [0, 1], [0, 1], [False, False])]
    for step in range(1, 5):
        env.act()
        sent.append(env.send(step, step, [0, 1], [0, 1], [False, False]))
        if step < 3:
            assert env.inserts.get(timeout=0.5) is None, f"pushed early at step {step}"
    first = env.transitions()
    assert (first.step, len(first.batch)) == (3, 6)
    want = np.concatenate([m.obs for m in sent[:3]])
    assert np.array_equal(first.batch.spatial, want)
    assert np.array_equal(first.batch.next_spatial, np.concatenate([m.obs for m in sent[1:4]]))
    env.act()
    last = env.send(5, 5, [0, 1], [0, 1], [True, True], [10.0, 10.0], final=True)
    second = env.transitions()
    assert (second.step, len(second.batch)) == (5, 4)
    assert np.array_equal(second.batch.next_spatial[2:], last.obs)
    assert second.batch.dones.tolist() == [False, False, True, True]
    monitor.wait_counter(AGENT_WORKER, "aw", "transitions_pushed", 10)
    # A clean stop sends what is held: a new episode's step 0 → 1 transitions.
    new = env.send(0, 6, [0, 1], [0, 1], [False, False])
    env.act()
    env.send(1, 7, [0, 1], [0, 1], [False, False])
    env.act()
    assert env.inserts.get(timeout=0.5) is None
    assert services.stop(proc) == 0
    held = env.transitions()
    assert (held.step, len(held.batch)) == (1, 2)
    assert np.array_equal(held.batch.spatial, new.obs)


def test_a_repeated_obs_gets_the_same_actions_and_adds_nothing(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    """The env resends a step's obs when its actions are late; the answer must not change."""
    s = open_client()
    env = FakeEnv(s, keys)
    services.start("agent_worker", "aw", slots=2, push_every=1, target_wait_s=0)
    monitor.wait_alive(AGENT_WORKER, "aw")
    bodies, slots = list(range(6)), [0, 1] * 3
    # ε = 1: acting again would draw new random actions (the same six: 1 in 5⁶).
    o0 = env.send(0, 0, bodies, slots, [False] * 6, epsilon=1.0)
    a0 = env.act()
    for _ in range(2):
        env.send_again(o0)
        again = env.act()
        assert (again.step, again.body_ids.tolist()) == (0, bodies)
        assert np.array_equal(again.actions, a0.actions)
    monitor.wait_counter(AGENT_WORKER, "aw", "obs_repeated", 2)
    o1 = env.send(1, 1, bodies, slots, [False] * 6, epsilon=1.0)
    t1 = env.transitions()  # one transition per body, from the first answer
    assert (t1.step, len(t1.batch)) == (1, 6)
    assert np.array_equal(t1.batch.actions, a0.actions)
    assert np.array_equal(t1.batch.next_spatial, o1.obs)
    env.act()
    assert env.inserts.get(timeout=0.5) is None
    assert monitor.counters(AGENT_WORKER, "aw")["transitions_pushed"] == 6
