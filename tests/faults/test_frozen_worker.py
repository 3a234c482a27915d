"""A frozen agent worker (SIGSTOP past every deadline, then SIGCONT): the env steps on with its
bodies at STAY, θ⁻ rounds close without it, and it is re-admitted on waking with the current
θ⁻; nothing it computed before the freeze lands in a newer round."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest
import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import Keys
from mapf.wire.messages import TargetMsg, WeightsMsg
from mapf.wire.pubsub import BoundedSubscriber
from tests.integration.services_helpers import Monitor, Services, wait_until

pytestmark = pytest.mark.slow
ROUND_DEADLINE_S = 2.0
ACTION_DEADLINE_S = 0.5
FREEZE_S = 15.0  # past the round deadline, the action deadline and zenoh's ~10 s lease
TARGET_EVERY = 50  # env steps per θ⁻ round: several rounds fit in the freeze


@dataclass
class Seen:
    """What a client of the router saw: every θ⁻ broadcast, every Σθ of each worker."""

    targets: BoundedSubscriber
    weights: BoundedSubscriber
    keys: Keys
    rounds: list[tuple[float, TargetMsg]] = field(default_factory=list)
    sums: dict[str, list[tuple[float, int]]] = field(default_factory=dict)

    def poll(self) -> None:
        now = time.monotonic()
        self.rounds += [(now, decode(TargetMsg, r.payload)) for r in self.targets.drain()]
        for r in self.weights.drain():
            parsed = self.keys.parse(r.key)
            worker = parsed.worker if parsed is not None else None
            self.sums.setdefault(str(worker), []).append((now, decode(WeightsMsg, r.payload).round))

    def version(self) -> int:
        self.poll()
        return max((m.version for _, m in self.rounds), default=-1)

    def since(self, t: float) -> list[TargetMsg]:
        self.poll()
        return [m for at, m in self.rounds if at >= t]


def test_a_frozen_worker_is_stepped_past_and_readmitted(
    services: Services, monitor: Monitor, open_client: Callable[[], zenoh.Session], keys: Keys
) -> None:
    services.base_env["MAPF_PRESET_OVERRIDES"] = f'{{"target_every": {TARGET_EVERY}}}'
    client = open_client()
    seen = Seen(BoundedSubscriber(client, keys.target("0"), maxsize=10_000),
                BoundedSubscriber(client, keys.team_weights("0"), maxsize=10_000), keys)
    procs = [services.start("replay", "rep"),
             services.start("target_averager", "avg", round_deadline_s=ROUND_DEADLINE_S),
             services.start("agent_worker", "w1"), services.start("agent_worker", "w2")]
    for p in procs:
        monitor.wait_alive(p.service, p.id)
    frozen = procs[3]
    services.start("env_worker", "env1", action_deadline_s=ACTION_DEADLINE_S)
    wait_until(lambda: any(m.contributors == ["w1", "w2"] for m in seen.since(0)), 150,
               "a θ⁻ round of both workers", step_s=0.2)

    frozen.popen.send_signal(signal.SIGSTOP)
    t_freeze = time.monotonic()
    env0 = monitor.counters("env_worker", "env1")
    while time.monotonic() < t_freeze + FREEZE_S:  # each θ⁻ stamped when it arrived
        seen.poll()
        time.sleep(0.1)
    env1 = monitor.counters("env_worker", "env1")
    v_wake = seen.version()
    frozen.popen.send_signal(signal.SIGCONT)
    t_wake = time.monotonic()

    # Frozen: the env stepped on, the bodies of the silent worker stood and were counted, and
    # rounds closed without it (those opened a deadline after the freeze).
    stepped = env1["global_step"] - env0["global_step"]
    assert stepped >= 5, (env0, env1)
    assert env1["missing_actions"] > env0["missing_actions"], (env0, env1)
    during = [m for m in seen.since(t_freeze + ROUND_DEADLINE_S + 1) if m.version <= v_wake]
    assert during, f"no θ⁻ round closed in {FREEZE_S}s of freeze"
    assert all(m.contributors == ["w1"] for m in during), [m.contributors for m in during]

    # Awake: the same process (never restarted) contributes to a newer round again and holds
    # the team's current θ⁻.
    wait_until(lambda: any("w2" in m.contributors for m in seen.since(t_wake)), 90,
               "w2 in a θ⁻ round after waking", step_s=0.2)
    assert frozen.popen.poll() is None, frozen.output()[-2000:]
    monitor.wait_alive("agent_worker", "w2", timeout_s=30)
    wait_until(lambda: monitor.counter("agent_worker", "w2", "target_version") >= v_wake, 30,
               "w2 on the current θ⁻")
    # Nothing from before the freeze in a newer round: every round w2 joined after waking is
    # newer than the team's version at waking and matches a Σθ that w2 sent for that round.
    rejoined = [m for m in seen.since(t_wake) if "w2" in m.contributors]
    sent = {rnd for _, rnd in seen.sums.get("w2", [])}
    assert all(m.version > v_wake and m.version in sent for m in rejoined), (
        [m.version for m in rejoined], v_wake, sorted(sent))
    avg = monitor.counters("target_averager", "avg")
    env2 = monitor.counters("env_worker", "env1")
    print(f"frozen {FREEZE_S}s: env stepped {stepped}, missing actions "
          f"{env1['missing_actions'] - env0['missing_actions']}, rounds without w2 {len(during)}, "
          f"first round with w2 again v{rejoined[0].version} "
          f"({rejoined[0].version - v_wake} after waking), stale Σθ rejected "
          f"{avg.get('stale_weights', 0)}, stale acts {env2.get('stale_acts', 0)}")
