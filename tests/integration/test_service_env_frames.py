"""The env worker's live-view frames: none while nobody subscribes, several while one does."""

from __future__ import annotations

import time
from collections.abc import Callable

import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import ENV_WORKER, Keys
from mapf.wire.messages import FrameMsg
from mapf.wire.pubsub import BoundedSubscriber
from tests.integration.fakes import FakeAgent, random_policy
from tests.integration.services_helpers import Monitor, Services, wait_until

Open = Callable[[], zenoh.Session]


def test_frames_only_while_a_viewer_subscribes(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    agent = FakeAgent(open_client(), keys, "fa", slots=2, policy=random_policy())
    other = BoundedSubscriber(open_client(), keys.all_metrics())  # not a frame subscriber
    proc = services.start("env_worker", "env1", frame_hz=20, action_deadline_s=2.0)
    try:
        # No viewer: at 20 Hz over ~3 s of steps, not one frame may be built or sent.
        steps0 = monitor.wait_counter(ENV_WORKER, "env1", "env_steps", 1, timeout_s=90)
        time.sleep(3.0)
        assert monitor.wait_counter(ENV_WORKER, "env1", "env_steps", steps0 + 50) > steps0
        assert monitor.counter(ENV_WORKER, "env1", "frames_sent") == 0

        viewer = BoundedSubscriber(open_client(), keys.all_frames(), maxsize=1000)
        wait_until(lambda: viewer.received >= 10, 20, "10 frames")
        got = viewer.drain()
        assert {r.key for r in got} == {keys.frame("env1")}
        frames = [decode(FrameMsg, r.payload) for r in got]  # each one valid at the edge
        assert {f.env for f in frames} == {"env1"}
        seqs = [f.seq for f in frames]
        assert seqs == sorted(seqs) and len(frames) >= 10
        assert len({(f.episode, f.step) for f in frames}) > 1  # the grid moves between frames
        wait_until(lambda: monitor.counter(ENV_WORKER, "env1", "frames_sent") >= 10, 10,
                   "frames_sent in metrics")

        # The viewer leaves: the frames stop within a moment (one may be on its way).
        viewer.close()
        time.sleep(1.0)
        sent = monitor.wait_counter(ENV_WORKER, "env1", "frames_sent", 10)
        time.sleep(2.5)
        assert monitor.counter(ENV_WORKER, "env1", "frames_sent") <= sent + 1
    finally:
        services.stop(proc)
        agent.close()
        other.close()

