"""Live-view frames: sent from the env loop at MAPF_FRAME_HZ, only while a viewer subscribes."""

from __future__ import annotations

import time

import zenoh

from mapf.wire.codec import encode
from mapf.wire.frames import world_frame
from mapf.wire.pubsub import matching
from mapf.world.grid import GridWorld
from services.common import Shell


class FrameSender:
    """One publisher on `env/<env>/frame`: DROP, lowest data priority, never waited for.

    Whether anyone listens is zenoh's matching status of the publisher (the router forwards
    subscriber declarations to us): read only when a frame is due, ~4 µs, so with no viewer
    nothing is built or sent. A viewer needs no rights beyond subscribing (the secure
    router's read-only monitor role), unlike a presence token it would have to declare.
    """

    def __init__(self, shell: Shell, env: str, team: str, hz: float) -> None:
        self.shell, self.env, self.team = shell, env, team
        self.key = shell.keys.frame(env)
        self.every_s = 1.0 / hz if hz > 0 else 0.0
        self.next_at = 0.0
        self.pub: zenoh.Publisher | None = None  # None: MAPF_FRAME_HZ=0, never a frame
        if hz > 0:
            # DATA_LOW: a frame never sits ahead of an obs/act (INTERACTIVE_HIGH) or the
            # data lane's weights; DROP: a congested link loses frames, never delays a step.
            self.pub = shell.session.declare_publisher(
                self.key, congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA_LOW,
            )
            shell.on_close(self.pub)
        shell.counters.zero("frames_sent")

    def maybe_send(self, world: GridWorld, episode: int, global_step: int, eps: float) -> None:
        """Send the world as a frame if one is due and some viewer subscribes."""
        if self.pub is None:
            return
        now = time.monotonic()
        if now < self.next_at:
            return
        self.next_at = now + self.every_s
        if not matching(self.pub):
            return
        msg = world_frame(world, self.shell.stamp(self.key), env=self.env, team=self.team,
                          episode=episode, global_step=global_step, epsilon=eps)
        self.pub.put(encode(msg))
        self.shell.counters.inc("frames_sent")
