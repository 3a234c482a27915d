"""Agent workers on two other "hosts" (network namespaces) train through one router; cut a host."""

from __future__ import annotations

import json
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, TARGET_AVERAGER, Keys
from mapf.wire.messages import TargetMsg
from mapf.wire.pubsub import BoundedSubscriber
from mapf.wire.session import open_session
from mapf.wire.settings import ZenohSettings
from tests.integration.services_helpers import (
    Monitor,
    Proc,
    Services,
    run_services,
    wait_until,
)
from tests.system.netns import Host, NetLab, NetnsUnavailable

pytestmark = pytest.mark.slow

PORT = 7447
TAU = 50  # env steps per θ⁻ round: several rounds a second once no step waits for a dead host
SLOTS = 4
A_WORKERS, B_WORKERS = ("a1", "a2"), ("b1",)
HUB_SERVICES = ((REPLAY, "rep"), (TARGET_AVERAGER, "avg"), (ENV_WORKER, "env1"))
READMIT_LIMIT_S = 60.0


@dataclass
class Seen:
    at: float  # monotonic time the test received it
    target: TargetMsg


class Targets:
    """Every θ⁻ broadcast the observer has received, with its arrival time."""

    def __init__(self, s: zenoh.Session, keys: Keys) -> None:
        self.sub = BoundedSubscriber(s, keys.target("0"), maxsize=10_000)
        self.seen: list[Seen] = []

    def poll(self) -> list[Seen]:
        for r in self.sub.drain():
            self.seen.append(Seen(time.monotonic(), decode(TargetMsg, r.payload)))
        return self.seen

    def wait(self, pred: Callable[[TargetMsg], bool], timeout_s: float, what: str) -> Seen:
        def check() -> Seen | None:
            return next((s for s in self.poll() if pred(s.target)), None)

        found = wait_until(check, timeout_s, what, step_s=0.1)
        assert found is not None  # wait_until returns a truthy value or raises
        return found

    def since(self, t: float) -> list[TargetMsg]:
        return [s.target for s in self.poll() if s.at >= t]

    @property
    def version(self) -> int:
        return max((s.target.version for s in self.poll()), default=0)


class Timeline:
    """Arrival times of the averager's metrics and every liveliness event, stamped in callbacks.

    The averager publishes metrics every 0.5 s, so a long gap between two of them means the
    router forwarded nothing in that time.
    """

    def __init__(self, s: zenoh.Session, keys: Keys) -> None:
        self.beats: list[float] = []
        self.events: list[tuple[float, str, bool]] = []  # (time, key, alive)
        self.sub = s.declare_subscriber(
            keys.metrics(TARGET_AVERAGER, "avg"), lambda _: self.beats.append(time.monotonic())
        )
        self.live = s.liveliness().declare_subscriber(
            keys.all_alive(),
            lambda smp: self.events.append(
                (time.monotonic(), str(smp.key_expr), smp.kind == zenoh.SampleKind.PUT)
            ),
        )

    def longest_gap(self, t0: float, t1: float) -> float:
        beats = [t0, *(b for b in self.beats if t0 <= b <= t1), t1]
        return max(b - a for a, b in zip(beats, beats[1:], strict=False))

    def vanished(self, t0: float, t1: float) -> list[str]:
        """Ids whose token went away between t0 and t1."""
        gone = {k.rsplit("/", 1)[-1] for t, k, up in self.events if t0 <= t <= t1 and not up}
        return sorted(gone)


class NsServices(Services):
    """Services started inside a host's namespace (`ip netns exec`), against the hub router."""

    def start_in(self, host: Host, service: str, service_id: str, **extra: Any) -> Proc:
        return self.spawn(["-m", f"services.{service}"], service, service_id, extra,
                          prefix=tuple(host.exec_prefix()))

    def router(self, host: Host) -> Proc:
        return self.spawn(["-m", "mapf.cli", "router", "--listen", self.endpoint],
                          "router", "router", {}, prefix=tuple(host.exec_prefix()))


@pytest.fixture
def lab() -> Iterator[NetLab]:
    """A hub namespace with a bridge; skipped where namespaces cannot be made."""
    try:
        net = NetLab()
    except NetnsUnavailable as e:
        pytest.skip(f"network namespaces cannot be made here: {e}")
    try:
        try:
            net.start()
        except NetnsUnavailable as e:
            pytest.skip(f"network namespaces cannot be made here: {e}")
        yield net
    finally:
        net.close()


@pytest.fixture
def system(lab: NetLab, request: pytest.FixtureRequest) -> Iterator[NsServices]:
    """Hosts a and b on the hub's bridge, the test on it from the root ns; logs in /tmp."""
    for label in ("a", "b"):
        lab.add_host(label)
    lab.add_host("obs", root=True)
    keys = Keys(f"netns-{uuid.uuid4().hex[:8]}")
    svc = NsServices(
        f"tcp/{lab.hub.addr}:{PORT}", keys, Path(tempfile.mkdtemp(prefix="netns_", dir="/tmp"))
    )
    svc.base_env = {"MAPF_PRESET_OVERRIDES": json.dumps({"target_every": TAU})}
    yield from run_services(svc, request)


def contributors(t: TargetMsg) -> set[str]:
    return set(t.contributors)


def test_workers_on_two_hosts_train_and_survive_a_cut_link(
    lab: NetLab, system: NsServices
) -> None:
    hub, a, b = lab.hub, lab.hosts["a"], lab.hosts["b"]
    system.router(hub)
    for h in (a, b, lab.hosts["obs"]):  # every host reaches the router by its bridge address
        lab.wait_tcp(h, hub.addr, PORT)
    s = open_session(ZenohSettings(mode="client", connect=[system.endpoint]), timeout_s=60)
    try:
        _scenario(lab, system, s, hub, a, b)
    finally:
        s.close()


def _scenario(
    lab: NetLab, system: NsServices, s: zenoh.Session, hub: Host, a: Host, b: Host
) -> None:
    t_start = time.monotonic()
    keys = system.keys
    monitor, targets, timeline = Monitor(s, keys), Targets(s, keys), Timeline(s, keys)
    system.start_in(hub, "replay", "rep")
    system.start_in(hub, "target_averager", "avg", round_deadline_s=2)
    for host, ids in ((a, A_WORKERS), (b, B_WORKERS)):
        for w in ids:
            system.start_in(host, "agent_worker", w, slots=SLOTS)
    everyone = set(A_WORKERS + B_WORKERS)
    for w in sorted(everyone):  # so that every episode maps bodies onto both hosts
        monitor.wait_alive(AGENT_WORKER, w, timeout_s=120)
    system.start_in(hub, "env_worker", "env1")

    def live_workers() -> float:
        return monitor.counter(TARGET_AVERAGER, "avg", "live_workers")

    def progress() -> tuple[float, float]:
        return (monitor.counter(ENV_WORKER, "env1", "env_steps"),
                monitor.counter(REPLAY, "rep", "transitions_inserted"))

    # (1) Training runs, and θ⁻ rounds average the workers of both hosts.
    both = targets.wait(lambda t: contributors(t) == everyone, 120, "a round of both hosts")
    assert both.target.slot_count == SLOTS * len(everyone)
    wait_until(lambda: live_workers() == len(everyone), 10, "the averager counting every worker")
    print(f"\n[netns] θ⁻ v{both.target.version} from {sorted(both.target.contributors)} "
          f"({both.target.slot_count} slots) {both.at - t_start:.1f}s after start; "
          f"averager live_workers {live_workers():.0f}")
    targets.wait(lambda t: t.version >= both.target.version + 2, 60, "two more rounds")
    v_cut = targets.version
    steps0, inserts0 = progress()

    # (2) Pull host a's cable at the hub: its workers drop out of the rounds, training goes on.
    t_cut = time.monotonic()
    lab.cut(a)
    first_without = targets.wait(
        lambda t: t.version > v_cut and not contributors(t) & set(A_WORKERS), 60,
        "a round without host a",
    )
    wait_until(lambda: live_workers() == len(B_WORKERS), 30, "the averager dropping host a")
    t_gone = time.monotonic()
    v_gone = targets.version
    targets.wait(lambda t: t.version >= v_gone + 3, 60, "three rounds after host a is gone")
    during = targets.since(first_without.at)
    assert during and all(contributors(t) == set(B_WORKERS) for t in during), [
        (t.version, t.contributors) for t in during
    ]
    steps1, inserts1 = progress()
    assert steps1 > steps0 and inserts1 > inserts0, (steps0, steps1, inserts0, inserts1)
    t_restore = time.monotonic()
    stall = timeline.longest_gap(t_cut, t_restore)
    dropped = [i for i in timeline.vanished(t_cut, t_restore) if i not in A_WORKERS]
    print(f"[netns] cut at v{v_cut}: first round without host a v{first_without.target.version} "
          f"{first_without.at - t_cut:.1f}s later, averager live_workers "
          f"{live_workers():.0f} {t_gone - t_cut:.1f}s later; {len(during)} rounds of "
          f"{sorted(B_WORKERS)} alone up to v{targets.version}; "
          f"env steps {steps0:.0f}→{steps1:.0f}, "
          f"replay inserts {inserts0:.0f}→{inserts1:.0f}; longest router silence {stall:.1f}s, "
          f"other sessions the router dropped: {dropped or 'none'}")

    # (3) Plug it back: host a's workers reconnect by themselves and are re-admitted.
    v_restore = targets.version
    lab.restore(a)
    back = targets.wait(
        lambda t: t.version > v_restore and contributors(t) == everyone, READMIT_LIMIT_S,
        "host a's workers back in a round",
    )
    wait_until(lambda: live_workers() == len(everyone), 10, "the averager counting host a again")

    def follows(w: str) -> Callable[[], bool]:
        return lambda: monitor.counter(AGENT_WORKER, w, "target_version") >= back.target.version

    for w in A_WORKERS:  # and they follow θ⁻ again
        wait_until(follows(w), 30, f"{w} applying θ⁻ v{back.target.version}")
    steps2, inserts2 = progress()
    assert steps2 > steps1 and inserts2 > inserts1, (steps1, steps2, inserts1, inserts2)
    missing = monitor.counter(ENV_WORKER, "env1", "missing_actions")
    print(f"[netns] restored at v{v_restore}: θ⁻ v{back.target.version} from "
          f"{sorted(back.target.contributors)} {back.at - t_restore:.1f}s later; env steps "
          f"{steps2:.0f}, replay inserts {inserts2:.0f}, missing actions {missing:.0f}; "
          f"{time.monotonic() - t_start:.1f}s in all")
    monitor.close()
