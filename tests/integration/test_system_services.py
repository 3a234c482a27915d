"""The whole system through zenoh: replay, averager, env and agent workers training `tiny`."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable

import pytest
import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, TARGET_AVERAGER, Keys
from mapf.wire.messages import ReplayInfo, TargetMsg
from mapf.wire.pubsub import BoundedSubscriber, query
from tests.integration.services_helpers import Monitor, Proc, Services, wait_until

Open = Callable[[], zenoh.Session]
pytestmark = pytest.mark.slow


class Targets:
    """Every θ⁻ broadcast of team 0 that the test has seen."""

    def __init__(self, s: zenoh.Session, keys: Keys) -> None:
        self.sub = BoundedSubscriber(s, keys.target("0"), maxsize=1000)
        self.seen: list[TargetMsg] = []

    def wait(self, pred: Callable[[TargetMsg], bool], timeout_s: float, what: str) -> TargetMsg:
        def check() -> TargetMsg | None:
            self.seen += [decode(TargetMsg, r.payload) for r in self.sub.drain()]
            return next((t for t in reversed(self.seen) if pred(t)), None)

        return wait_until(check, timeout_s, what, step_s=0.2)


def replay_info(s: zenoh.Session, keys: Keys) -> ReplayInfo | None:
    replies = query(s, keys.replay_info("0"), timeout_s=2)
    return decode(ReplayInfo, replies[0].payload) if replies else None


def test_tiny_trains_through_zenoh(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    s = open_client()
    targets = Targets(s, keys)
    procs = [
        services.start("replay", "rep"), services.start("target_averager", "avg"),
        services.start("agent_worker", "w1"), services.start("agent_worker", "w2"),
    ]
    for w in ("w1", "w2"):  # so that every episode maps bodies onto both
        monitor.wait_alive(AGENT_WORKER, w)
    # A generous deadline: on two shared cores a reply can be slow; a missing one is a bug.
    procs.append(services.start("env_worker", "env1", action_deadline_s=5))
    t3 = targets.wait(lambda t: t.version >= 3, 150, "θ⁻ version 3")
    assert t3.contributors == ["w1", "w2"] and t3.slot_count == 16, t3.contributors
    monitor.poll()
    assert len(monitor.episodes) >= 3
    for _, result in monitor.episodes:
        assert 0.0 <= result["completion"] <= 1.0 and result["workers"] == 2, result
    for w in ("w1", "w2"):
        assert monitor.counter(AGENT_WORKER, w, "updates") > 0
        assert monitor.counter(AGENT_WORKER, w, "target_version") >= 2
    info = replay_info(s, keys)
    assert info is not None and info.size > 0 and info.seq_gaps == 0 and info.rejected == 0
    assert monitor.counter(ENV_WORKER, "env1", "missing_actions") == 0
    t0 = time.monotonic()
    for p in procs:  # all at once, as on Ctrl-C
        p.popen.send_signal(signal.SIGTERM)
    assert [services.stop(p, sig=None, timeout_s=30) for p in procs] == [0] * len(procs)
    # Each stops in ~2-3 s here; five at once on two cores shared with other runs take longer.
    assert time.monotonic() - t0 < 20


def test_workers_join_and_die_and_the_replay_restarts(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    s = open_client()
    targets = Targets(s, keys)
    ckpt = {"checkpoint_dir": services.tmp / "ckpt", "checkpoint_every_s": 1}
    rep = services.start("replay", "rep", **ckpt)
    services.start("target_averager", "avg", round_deadline_s=2)
    w1 = services.start("agent_worker", "w1")
    services.start("env_worker", "env1")
    targets.wait(lambda t: t.contributors == ["w1"], 120, "a round of w1 alone")

    services.start("agent_worker", "w2")  # joins mid-run, from the newest θ⁻
    both = targets.wait(lambda t: t.contributors == ["w1", "w2"], 120, "a round of both")
    _kill(services, monitor, w1)  # dies mid-run: training goes on without it
    alone = targets.wait(
        lambda t: t.version > both.version and t.contributors == ["w2"], 120, "w2 alone"
    )
    assert monitor.counter(AGENT_WORKER, "w2", "target_version") >= both.version

    before = replay_info(s, keys)
    assert before is not None and before.size > 0
    _kill(services, monitor, rep)
    time.sleep(1.0)  # w2 keeps pushing into the void: those messages are lost
    services.start("replay", "rep", **ckpt)
    monitor.wait_alive(REPLAY, "rep")
    after = wait_until(
        lambda: (i := replay_info(s, keys)) is not None and i.seq_gaps > 0 and i, 60,
        "the restarted replay counting the loss",
    )
    assert after.size > 0 and monitor.counter(REPLAY, "rep", "restored") > 0
    targets.wait(lambda t: t.version > alone.version + 1, 120, "training going on")
    assert monitor.counter(TARGET_AVERAGER, "avg", "live_workers") == 1


def _kill(services: Services, monitor: Monitor, proc: Proc) -> None:
    services.stop(proc, signal.SIGKILL)
    monitor.wait_gone(proc.service, proc.id)
