"""A team under docker compose, for real: build, up, scale agent workers 1 → 3 → 1, down, up.

Everything is observed from outside the containers: a zenoh client on this host (the router's
published port) reads every θ⁻ broadcast (who contributed to each round), the services'
metrics and the replay's `info` query. scripts/compose_e2e.sh `prepare` starts the engine and
builds the image; the test stops what it started. Marker `docker` (`.ci/run` runs it).
"""

from __future__ import annotations

import json
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from mapf.wire.codec import decode
from mapf.wire.keys import Keys
from mapf.wire.messages import ReplayInfo, TargetMsg
from mapf.wire.pubsub import BoundedSubscriber, query
from mapf.wire.session import open_session
from mapf.wire.settings import ZenohSettings
from tests.deploy.compose_files import ROOT, clean_env
from tests.integration.services_helpers import Monitor, wait_until

# A cold build (a fresh machine: engine, base image, torch) takes most of this.
pytestmark = [pytest.mark.docker, pytest.mark.slow, pytest.mark.timeout(2400)]

RUN = "e2e"
SCRIPT = ROOT / "scripts" / "compose_e2e.sh"


@pytest.fixture(scope="module")
def prepared() -> Iterator[dict[str, Any]]:
    """Engine up and image built (its JSON report); the engine stopped after, if we started it."""
    t0 = time.monotonic()
    r = subprocess.run(["bash", str(SCRIPT), "prepare"], capture_output=True, text=True,
                       timeout=3000, cwd=ROOT)
    assert r.returncode == 0, f"compose_e2e.sh prepare failed:\n{r.stderr[-4000:]}"
    report = json.loads(r.stdout.strip().splitlines()[-1])
    report["prepare_s"] = round(time.monotonic() - t0, 1)
    print(f"\ncompose_e2e prepare: {json.dumps(report)}")
    try:
        yield report
    finally:
        subprocess.run(["bash", str(SCRIPT), "stop-engine"], timeout=120, cwd=ROOT)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Compose:
    """docker-compose of one project of this test, with the team's settings."""

    project: str
    files: list[str]
    env: dict[str, str]

    def __call__(self, *args: str, timeout: float = 300) -> str:
        cmd = ["docker-compose", "-p", self.project, *self.files, *args]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                           env=self.env)
        assert r.returncode == 0, f"{' '.join(args)} failed:\n{r.stdout[-2000:]}{r.stderr[-4000:]}"
        return r.stdout

    def remove(self) -> str | None:
        """`down -v`, retried while an earlier stop is still under way; the error if it stays."""
        cmd = ["docker-compose", "-p", self.project, *self.files, "down", "-v", "--remove-orphans"]
        for attempt in range(4):
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT,
                               env=self.env)
            if r.returncode == 0:
                return None
            time.sleep(5 * (attempt + 1))
        return r.stderr[-2000:]

    def scale(self, n: int) -> None:
        self("up", "-d", "--no-build", "--no-recreate", "--scale", f"agent_worker={n}")


@dataclass
class Observer:
    """What a client on this host sees: θ⁻ rounds, metrics, the replay's counters."""

    endpoint: str
    keys: Keys = field(default_factory=lambda: Keys(RUN))

    def __post_init__(self) -> None:
        self.session = open_session(ZenohSettings(mode="client", connect=[self.endpoint]),
                                    timeout_s=60)
        self.targets = BoundedSubscriber(self.session, self.keys.all_targets(), maxsize=10_000)
        self.monitor = Monitor(self.session, self.keys)
        self.rounds: list[tuple[int, int]] = []  # (version, contributors) of every broadcast
        self.closed = False

    def poll(self) -> None:
        for r in self.targets.drain():
            msg = decode(TargetMsg, r.payload)
            self.rounds.append((msg.version, len(msg.contributors)))

    def env_steps(self) -> int:
        self.monitor.poll()
        return int(sum(m.counters.get("env_steps", 0) for (svc, _), m in
                       self.monitor.latest.items() if svc == "env_worker"))

    def wait_rounds(self, contributors: int, count: int, after: int, timeout_s: float) -> int:
        """Wait for `count` rounds newer than version `after` averaged over `contributors`
        workers; returns the newest version seen."""
        def enough() -> bool:
            self.poll()
            got = [v for v, c in self.rounds if v > after and c == contributors]
            return len(got) >= count
        wait_until(enough, timeout_s, f"{count} θ⁻ rounds over {contributors} workers "
                   f"(seen: {self.rounds[-8:]})", step_s=0.2)
        return max(v for v, _ in self.rounds)

    def replay_info(self) -> ReplayInfo:
        def ask() -> ReplayInfo | None:
            replies = query(self.session, self.keys.replay_info("0"), timeout_s=2)
            ok = [r for r in replies if r.kind == "reply"]
            return decode(ReplayInfo, ok[0].payload) if ok else None
        return wait_until(ask, 90, "the replay's info", step_s=0.5)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.monitor.close()
        self.targets.close()
        self.session.close()


def eval_in_image(compose: Compose) -> tuple[dict[str, Any], dict[str, Any]]:
    """`mapf eval` from the image on the recorder's volume: θ⁻ and the random walk."""
    run_dir = f"/data/runs/{RUN}"
    script = (f"ls {run_dir}/target.pt {run_dir}/metrics.jsonl >&2 && "
              f"mapf eval {run_dir} --episodes 30 --json /tmp/l.json >&2 && "
              f"mapf eval {run_dir} --policy random --episodes 30 --json /tmp/r.json >&2 && "
              "cat /tmp/l.json && echo && cat /tmp/r.json")
    out = compose("run", "--rm", "--no-deps", "recorder", "sh", "-c", script, timeout=600)
    learned, end = json.JSONDecoder().raw_decode(out.strip())
    random_walk, _ = json.JSONDecoder().raw_decode(out.strip()[end:].strip())
    return learned, random_walk


def test_compose_team_scales_and_restores(prepared: dict[str, Any]) -> None:
    port = free_port()
    # Where the engine runs the vfs storage driver (compose_e2e.sh falls back to it when the
    # kernel has no overlay2) every container holds a full copy of the 1.5 GB image: creating
    # or removing six of them can outlast compose's default 60 s HTTP timeout.
    env = clean_env(
        COMPOSE_HTTP_TIMEOUT="600", DQN_IMAGE=prepared["image"], ROUTER_PORT=str(port),
        ROUTER_REST_PORT=str(free_port()), VIEW_PORT=str(free_port()),
        MAPF_RUN=RUN, MAPF_PRESET="tiny", MAPF_METRICS_INTERVAL_S="1",
        MAPF_CHECKPOINT_EVERY_S="5", MAPF_TARGET_EVERY_S="5", MAPF_ROUND_DEADLINE_S="3",
    )
    compose = Compose(f"mapf-e2e-{port}", prepared["compose_files"].split(), env)
    t0 = time.monotonic()
    timings: dict[str, float] = {}
    observers: list[Observer] = []

    def observe() -> Observer:
        observers.append(Observer(f"tcp/127.0.0.1:{port}"))
        return observers[-1]

    try:
        compose.scale(1)
        obs = observe()
        v = obs.wait_rounds(contributors=1, count=3, after=0, timeout_s=240)
        timings["first_rounds_s"] = time.monotonic() - t0
        for n in (3, 1):
            steps = obs.env_steps()
            compose.scale(n)
            v = obs.wait_rounds(contributors=n, count=3, after=v, timeout_s=180)
            wait_until(lambda: obs.env_steps() > steps + 200, 120,  # noqa: B023 (used at once)
                       f"training going on with {n} agent workers")
            timings[f"scaled_to_{n}_s"] = time.monotonic() - t0
        rounds = len(obs.rounds)
        before = obs.replay_info()
        obs.close()
        compose("down", timeout=300)  # the replay checkpoints on its clean stop
        timings["down_s"] = time.monotonic() - t0

        learned, random_walk = eval_in_image(compose)
        assert learned["completion"] > random_walk["completion"], (learned, random_walk)
        timings["eval_s"] = time.monotonic() - t0

        compose.scale(1)
        obs = observe()
        after = obs.replay_info()
        # Restored from the `checkpoints` volume, then growing again.
        assert after.inserts >= before.inserts and after.size >= min(before.size, after.capacity)
        wait_until(lambda: obs.replay_info().inserts > after.inserts, 120,
                   "inserts after the restart")
        timings["total_s"] = time.monotonic() - t0
        print(f"\ncompose_e2e: {json.dumps({k: round(v, 1) for k, v in timings.items()})} "
              f"{rounds} θ⁻ rounds seen; "
              f"replay before down {before.size}/{before.inserts}, after up "
              f"{after.size}/{after.inserts}; held-out completion θ⁻ {learned['completion']:.3f}"
              f" vs random walk {random_walk['completion']:.3f}")
    finally:
        for o in observers:
            o.close()
        left = compose.remove()
    assert left is None, f"down -v failed: {left}"
