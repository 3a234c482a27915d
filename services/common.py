"""The shell every service shares: settings or exit 2, signals, session, token, metrics."""

from __future__ import annotations

import faulthandler
import importlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from types import FrameType
from typing import Any, TypeVar

import zenoh

from mapf.wire.codec import Rejections, WireError, encode
from mapf.wire.keys import check_id
from mapf.wire.liveliness import declare_alive
from mapf.wire.messages import CtlMsg, Message, MetricsMsg
from mapf.wire.pubsub import BoundedSubscriber, Publishers, QueryQueue, Received, undeclare_all
from mapf.wire.seq import SeqTracker, Stamp, Stamper
from mapf.wire.session import SessionError, open_session
from mapf.wire.settings import ServiceSettings, SettingsError, load_settings
from services.counters import Counters

EXIT_SETTINGS = 2  # a bad MAPF_ variable: the service never starts
EXIT_NO_ROUTER = 3
SLOTS = "slots"  # agent workers' metrics counter holding their slot count (the env reads it)
S = TypeVar("S", bound=ServiceSettings)
M = TypeVar("M", bound=Message)
Gauges = Callable[[], Mapping[str, int | float]]


def load_or_exit(cls: type[S]) -> S:
    """Settings from MAPF_* variables; on any bad value print what is wrong and exit 2."""
    try:
        return load_settings(cls)
    except SettingsError as e:
        print(f"{cls.__name__}: {e}", file=sys.stderr)
        raise SystemExit(EXIT_SETTINGS) from None


class StopEvent(threading.Event):
    """A threading.Event that remembers when it was first set (to time a service's stop)."""

    set_at: float | None = None

    def set(self) -> None:
        if self.set_at is None:
            self.set_at = time.monotonic()
        super().set()


def stop_on_signals(stop: StopEvent | None = None) -> StopEvent:
    """An event set by the first SIGTERM/SIGINT; a second one gets the default (hard) action."""
    stop = stop if stop is not None else StopEvent()

    def handler(signum: int, frame: FrameType | None) -> None:
        # Defaults back first: a second signal arriving inside stop.set() would otherwise run
        # this handler again there and block for ever on the event's lock, which the outer
        # call holds (seen: a replay left running after its `mapf up` was SIGKILLed).
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


class Shell:
    """One service instance on zenoh: session, token, publishers, stamps, rejections, metrics.

    Callbacks only enqueue (BoundedSubscriber/QueryQueue) and set `wake`, so a main loop can
    sleep on one event for all its inputs. Declare the service's own subscribers first, then
    `ready()` announces the liveliness token and starts publishing metrics.
    """

    def __init__(self, service: str, settings: ServiceSettings, stop: threading.Event) -> None:
        self.service = service
        self.settings = settings
        self.id = check_id(settings.service_id, "MAPF_SERVICE_ID")
        self.keys = settings.keys()
        self.stop = stop
        self.wake = threading.Event()
        self.log = logging.getLogger(f"services.{service}")
        self.counters = Counters()
        self.rejections = Rejections(self.log)
        self.seqs = SeqTracker()
        self.stamper = Stamper(self.id)
        self.session: zenoh.Session = open_session(settings, stop=stop)
        self.pubs = Publishers(self.session)
        self.metrics_key = self.keys.metrics(service, self.id)
        self._subs: dict[str, BoundedSubscriber] = {}
        self._queryables: dict[str, QueryQueue] = {}
        self._gauges: list[Gauges] = []
        self._closers: list[Any] = []
        self._token: zenoh.LivelinessToken | None = None
        self._metrics_thread: threading.Thread | None = None
        self._metrics_lock = threading.Lock()  # one metrics message at a time: seq stays ordered
        self._ctl = self.subscribe("ctl", self.keys.all_ctl(), maxsize=256)
        self._metrics_queries = QueryQueue(self.session, self.metrics_key, maxsize=16)

    # ---- declarations ----------------------------------------------------------------------
    def subscribe(self, name: str, key_expr: str, maxsize: int = 1024) -> BoundedSubscriber:
        sub = BoundedSubscriber(self.session, key_expr, maxsize, wake=self.wake)
        self._subs[name] = sub
        return sub

    def queryable(self, name: str, key_expr: str, maxsize: int = 64) -> QueryQueue:
        qq = QueryQueue(self.session, key_expr, maxsize, wake=self.wake)
        self._queryables[name] = qq
        return qq

    def add_gauges(self, gauges: Gauges) -> None:
        """Service-specific values read at each metrics message (from the metrics thread)."""
        self._gauges.append(gauges)

    def on_close(self, obj: Any) -> None:
        """Something else to undeclare/close at shutdown (watchers, extra publishers)."""
        self._closers.append(obj)

    def ready(self) -> None:
        """Announce the service (liveliness) and start the metrics thread."""
        # Keep the reference: a dropped token is undeclared at once.
        self._token = declare_alive(self.session, self.keys.alive(self.service, self.id))
        self._metrics_thread = threading.Thread(
            target=self._metrics_loop, name="metrics", daemon=True
        )
        self._metrics_thread.start()
        self.log.info("%s %s up (run %s)", self.service, self.id, self.settings.run)

    # ---- receiving -------------------------------------------------------------------------
    def decode(self, model: type[M], r: Received, track_seq: bool = True) -> M | None:
        """The message in `r`, or None after counting and logging (once) the rejection."""
        limit = min(model.MAX_BYTES, self.settings.max_message_bytes)
        msg = self.rejections.decode(model, r.key, r.payload, max_bytes=limit)
        if msg is not None and track_seq:
            self.seqs.observe(msg.producer, msg.epoch, msg.seq, r.key)
        return msg

    def reject(self, key: str, reason: str, detail: str = "") -> None:
        """Count a well-formed message that makes no sense here (wrong team, spec, env…)."""
        self.rejections.record(key, WireError(reason, detail))

    def wait(self, timeout_s: float) -> None:
        """Sleep until some input arrives, the timeout passes, or a stop is asked for."""
        if self.wake.wait(timeout_s):
            self.wake.clear()

    def poll_ctl(self) -> set[str]:
        """Verbs received on ctl/* since the last call; `stop` also sets the stop event."""
        verbs: set[str] = set()
        for r in self._ctl.drain():
            msg = self.decode(CtlMsg, r)
            if msg is not None:
                verbs.add(msg.verb)
                self.log.info("ctl %s (%s)", msg.verb, msg.reason or "no reason given")
        if "stop" in verbs:
            self.stop.set()
        return verbs

    @property
    def stopping(self) -> bool:
        return self.stop.is_set()

    # ---- sending ---------------------------------------------------------------------------
    def stamp(self, key: str) -> Stamp:
        """(producer, epoch, seq) for the next message on `key`."""
        return self.stamper.stamp(key)

    def publish(self, key: str, msg: Message) -> int:
        return self.pubs.publish(key, msg)

    # ---- metrics ---------------------------------------------------------------------------
    def metrics_counters(self) -> dict[str, int | float]:
        out: dict[str, int | float] = {}
        for name, sub in self._subs.items():
            out[f"received.{name}"] = sub.received
            out[f"queue_dropped.{name}"] = sub.dropped
        for name, qq in self._queryables.items():
            out[f"queries.{name}"] = qq.received
            out[f"queue_dropped.{name}"] = qq.dropped
        rejected = self.rejections.as_dict()
        out["rejected"] = sum(rejected.values())
        out.update({f"rejected.{k}": v for k, v in rejected.items()})
        out.update(self.seqs.counters())
        out.update(self.counters.snapshot())
        for g in self._gauges:
            out.update(g())
        return out

    def publish_metrics(self, episode_result: Mapping[str, Any] | None = None) -> bytes:
        """Put one MetricsMsg on metrics/<service>/<id>; returns its payload."""
        with self._metrics_lock:
            msg = MetricsMsg(
                **self.stamp(self.metrics_key), service=self.service, id=self.id,
                counters=self.metrics_counters(), team=self.settings.team,
                episode_result=dict(episode_result) if episode_result is not None else None,
            )
            data = encode(msg)
            self.pubs.put(self.metrics_key, data)
            return data

    def _metrics_loop(self) -> None:
        # Also answers GET metrics/<service>/<id> with fresh counters (how the env worker
        # learns an agent worker's slot count).
        interval = self.settings.metrics_interval_s
        next_at = time.monotonic()
        while not self.stop.is_set():
            try:
                if time.monotonic() >= next_at:
                    self.publish_metrics()
                    next_at = time.monotonic() + interval
                q = self._metrics_queries.get(timeout=min(0.2, max(next_at - time.monotonic(), 0)))
                if q is not None:
                    q.reply(self.metrics_key, self._snapshot_payload())
                    q.drop()
            except Exception:  # metrics must never take the service down
                self.log.exception("metrics loop")
                time.sleep(interval)

    def _snapshot_payload(self) -> bytes:
        msg = MetricsMsg(
            **self.stamp("query"), service=self.service, id=self.id,
            counters=self.metrics_counters(), team=self.settings.team,
        )
        return encode(msg)

    # ---- shutdown --------------------------------------------------------------------------
    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        self.stop.set()
        if self._metrics_thread is not None:
            self._metrics_thread.join(2.0)
            self._metrics_thread = None
            try:
                self.publish_metrics()  # the final counters
            except Exception:
                self.log.exception("final metrics")
        objs: list[Any] = [self._token] if self._token is not None else []
        objs += [*self._closers, *self._subs.values(), *self._queryables.values()]
        objs += [self._metrics_queries, self.pubs]
        self._token = None
        undeclare_all(*objs)
        self._subs.clear()
        self._queryables.clear()
        self._closers.clear()
        try:
            self.session.close()
        except Exception:
            self.log.exception("session close")

    def __enter__(self) -> Shell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def exit_now(code: int) -> None:
    """Exit once the service has closed: flush the logs and skip the interpreter's teardown.

    By then every file is written and the session is closed; what is left is unloading torch
    (~0.5 s of CPU per process, seen: five services exiting at once on two cores took 2 s).
    """
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def service_main(service: str, settings_cls: type[S], module: str) -> int:
    """What every `python -m services.<name>` does: settings, logging, signals, shell, run.

    `module` (which holds `run(settings, shell)`) is imported only once the settings are
    valid, so a bad variable is reported at once, before torch loads.
    """
    settings = load_or_exit(settings_cls)
    run: Callable[[S, Shell], int | None] = importlib.import_module(module).run
    logging.basicConfig(
        level=settings.log_level,
        format=f"%(asctime)s %(levelname)s {service}[{settings.service_id}] %(message)s",
    )
    stop = stop_on_signals()
    faulthandler.register(signal.SIGUSR1)  # `kill -USR1 <pid>` dumps every thread's stack
    try:
        shell = Shell(service, settings, stop)
    except SessionError as e:
        if stop.is_set():  # asked to stop before any router answered: a clean exit
            return 0
        logging.getLogger(f"services.{service}").error("%s", e)
        return EXIT_NO_ROUTER
    with shell:
        code = int(run(settings, shell) or 0)
        loop_out = time.monotonic()
    if stop.set_at is not None:  # where a slow stop spends its time: the loop, or the close
        shell.log.info("stopped %.2fs after the signal (its loop ended after %.2fs)",
                       time.monotonic() - stop.set_at, loop_out - stop.set_at)
    return code
