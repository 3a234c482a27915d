"""The live source: liveliness, metrics and (only while a page is open) frames, from zenoh."""

from __future__ import annotations

import logging

import zenoh

from mapf.view.state import ViewState
from mapf.wire.codec import Rejections
from mapf.wire.frames import frame_json
from mapf.wire.keys import Keys, alive_of, metrics_of, parse_key
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.messages import FrameMsg, MetricsMsg
from mapf.wire.pubsub import BoundedSubscriber, undeclare_all
from mapf.wire.seq import SeqTracker

log = logging.getLogger("mapf.view")
METRICS_QUEUE = 4096
FRAME_QUEUE = 64  # a page draws the newest frame per env; older ones only wait to be dropped


class LiveSource:
    """Follows one run (`run`, or the first with an env worker alive) on an open session.

    The zenoh callbacks only queue (BoundedSubscriber, LivelinessWatcher); `poll` decodes
    and feeds the state from the web app's loop. The frame subscriber exists only while
    `watch(True)`: an env worker sends frames only while it matches some subscriber.
    """

    def __init__(
        self, session: zenoh.Session, state: ViewState, run: str | None, episodes: bool = True
    ) -> None:
        self.session, self.state = session, state
        self.run = run
        # False when a run directory is shown too: its metrics.jsonl holds the same episodes
        # (on `mapf up`'s clock) and the zero-shot probes; one source per curve.
        self.episodes = episodes
        self.rejections = Rejections(log)
        self.seqs = SeqTracker()
        self.alive = LivelinessWatcher(session, alive_of(run))
        self.metrics = BoundedSubscriber(session, metrics_of(run), METRICS_QUEUE)
        self.frames: BoundedSubscriber | None = None
        self.watching = False
        state.run = run

    def watch(self, on: bool) -> None:
        """Subscribe to the run's frames while some page is open, and only then."""
        self.watching = on
        if on and self.frames is None and self.run is not None:
            self.frames = BoundedSubscriber(self.session, Keys(self.run).all_frames(), FRAME_QUEUE)
        elif not on and self.frames is not None:
            undeclare_all(self.frames)
            self.frames = None

    def _mine(self, key: str) -> tuple[str, str, str] | None:
        """(kind, service or env, id) of a key of the followed run; picks the run if unset."""
        parsed = parse_key(key)
        if parsed is None:
            return None
        run, p = parsed
        if self.run is None and p.kind == "alive" and p.service == "env_worker":
            self.run = self.state.run = run
            log.info("following run %s", run)
            self.watch(self.watching)
        if run != self.run:
            return None
        return p.kind, str(p.service or p.env), str(p.id or "")

    def poll(self) -> None:
        """Everything queued since the last call into the state."""
        for key, up in self.alive.poll():
            mine = self._mine(key)
            if mine is not None and mine[0] == "alive":
                self.state.on_alive(mine[1], mine[2], up)
        for r in self.metrics.drain():
            if self._mine(r.key) is None:
                continue
            msg = self.rejections.decode(MetricsMsg, r.key, r.payload)
            if msg is None:
                continue
            self.seqs.observe(msg.producer, msg.epoch, msg.seq, r.key)
            self.state.on_counters(msg.service, msg.id, msg.counters)
            if msg.episode_result is not None and self.episodes:
                self.state.on_episode(msg.episode_result)
        if self.frames is not None:
            newest: dict[str, FrameMsg] = {}
            for r in self.frames.drain():
                f = self.rejections.decode(FrameMsg, r.key, r.payload)
                if f is not None:
                    newest[f.env] = f
            for f in newest.values():
                self.state.on_frame(frame_json(f))

    def counters(self) -> dict[str, int]:
        """The viewer's own losses: queue drops and rejected payloads."""
        return {"metrics_dropped": self.metrics.dropped,
                "frames_dropped": self.frames.dropped if self.frames else 0,
                "rejected": sum(self.rejections.as_dict().values())}

    def close(self) -> None:
        undeclare_all(self.alive, self.metrics, *([self.frames] if self.frames else []))
