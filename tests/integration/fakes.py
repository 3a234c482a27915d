"""Test stand-ins for the other side of a service: an agent worker, an env, a replay, θ⁻."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
import zenoh

from mapf.wire.codec import decode, encode
from mapf.wire.keys import AGENT_WORKER, Keys
from mapf.wire.liveliness import declare_alive
from mapf.wire.messages import ActMsg, MetricsMsg, ObsMsg, SampleReply
from mapf.wire.pubsub import BoundedSubscriber, Publishers, QueryQueue
from mapf.wire.seq import Stamper

Policy = Callable[[ObsMsg], np.ndarray | None]  # actions for the bodies not done; None = silent


class Serving:
    """A background thread answering one queryable with `answer(query) -> bytes | None`."""

    def __init__(
        self, session: zenoh.Session, key: str, answer: Callable[[zenoh.Query], bytes | None]
    ) -> None:
        self.qq = QueryQueue(session, key)
        self.key, self.answer = key, answer
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while not self.stop.is_set():
            q = self.qq.get(timeout=0.05)
            if q is None:
                continue
            data = self.answer(q)
            if data is not None:
                q.reply(self.key, data)
            q.drop()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.qq.close()


class FakeAgent:
    """Looks like an agent worker to an env: token, slot count on GET metrics, acts by policy."""

    def __init__(
        self, session: zenoh.Session, keys: Keys, name: str, slots: int, policy: Policy,
        copies: int = 1,
    ) -> None:
        self.keys, self.name, self.slots, self.policy = keys, name, slots, policy
        self.copies = copies  # each answer sent this many times
        self.stamper = Stamper(name)
        self.pubs = Publishers(session)
        self.obs: list[ObsMsg] = []
        self.sub = BoundedSubscriber(session, keys.obs_for_worker(name), maxsize=100_000)
        self.info = Serving(session, keys.metrics(AGENT_WORKER, name), self._metrics)
        self.token = declare_alive(session, keys.alive(AGENT_WORKER, name))
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._act_loop, daemon=True)
        self.thread.start()

    def _metrics(self, q: zenoh.Query) -> bytes:
        key = self.keys.metrics(AGENT_WORKER, self.name)
        return encode(MetricsMsg(**self.stamper.stamp(key), service=AGENT_WORKER, id=self.name,
                                 counters={"slots": self.slots}))

    def _act_loop(self) -> None:
        while not self.stop.is_set():
            r = self.sub.get(timeout=0.05)
            if r is None:
                continue
            msg = decode(ObsMsg, r.payload)
            self.obs.append(msg)
            going = ~msg.dones
            if msg.episode_done or not going.any():
                continue
            actions = self.policy(msg)
            if actions is None:
                continue
            key = self.keys.act(msg.env, self.name)
            for _ in range(self.copies):
                self.pubs.publish(key, ActMsg(
                    **self.stamper.stamp(key), env=msg.env, episode=msg.episode, step=msg.step,
                    body_ids=msg.body_ids[going], actions=actions.astype(np.int8),
                ))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.token.undeclare()
        self.info.close()
        self.sub.close()
        self.pubs.close()


def random_policy(seed: int = 0) -> Policy:
    rng = np.random.default_rng(seed)
    return lambda m: rng.integers(0, 5, int((~m.dones).sum()))


def sample_answer(batch_for: Callable[[int], SampleReply]) -> Callable[[zenoh.Query], bytes]:
    """A replay stand-in: answers `?n=` with `batch_for(n)`."""
    return lambda q: encode(batch_for(int(q.parameters.get("n") or 0)))
