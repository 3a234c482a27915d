"""SIGTERM under full load: every service exits cleanly within 5 s, its liveliness token goes
at once, the replay's last checkpoint is complete and no half-written file is left."""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import Keys
from mapf.wire.messages import TargetMsg
from mapf.wire.pubsub import BoundedSubscriber
from tests.integration.services_helpers import Monitor, Proc, Services, wait_until
from tests.system.test_up import assert_no_children, run_id, start_training

pytestmark = pytest.mark.slow
STOP_WITHIN_S = 5.0
TOKEN_AFTER_EXIT_S = 1.0  # a clean stop undeclares its token; a crash would wait for the lease


def half_written(*dirs: Path) -> list[Path]:
    """Files an atomic writer leaves only when interrupted mid-write."""
    return [p for d in dirs if d.exists() for p in d.rglob("*") if p.name.endswith(".tmp")]


def newest_version(sub: BoundedSubscriber, seen: list[int]) -> int:
    seen += [decode(TargetMsg, r.payload).version for r in sub.drain()]
    return max(seen, default=-1)


def stop_and_time(services: Services, monitor: Monitor, proc: Proc) -> tuple[float, float]:
    """SIGTERM `proc`; seconds until it exited, and from then until its token was gone."""
    t0 = time.monotonic()
    proc.popen.send_signal(signal.SIGTERM)
    rc = services.stop(proc, sig=None, timeout_s=30)
    exited = time.monotonic()
    assert rc == 0, f"{proc.id} exited {rc}:\n{proc.output()[-2000:]}"
    monitor.wait_gone(proc.service, proc.id, timeout_s=10)
    return exited - t0, time.monotonic() - exited


def test_every_service_stops_cleanly_under_load(
    services: Services, monitor: Monitor, open_client: Callable[[], zenoh.Session], keys: Keys
) -> None:
    ckpt, run_dir = services.tmp / "replay-ckpt", services.tmp / "recorded"
    targets = BoundedSubscriber(open_client(), keys.target("0"), maxsize=1000)
    seen: list[int] = []
    procs = {
        "replay": services.start("replay", "rep", checkpoint_dir=ckpt, checkpoint_every_s=1),
        "target_averager": services.start("target_averager", "avg"),
        "agent_worker": services.start("agent_worker", "w1"),
        "agent_worker_2": services.start("agent_worker", "w2"),
        "recorder": services.start("recorder", "rec", run_dir=run_dir),
    }
    for p in procs.values():
        monitor.wait_alive(p.service, p.id)
    procs["env_worker"] = services.start("env_worker", "env1", action_deadline_s=5)
    # Full load: episodes stepping, both workers updating, θ⁻ rounds closing, checkpoints.
    wait_until(lambda: newest_version(targets, seen) >= 3, 150, "θ⁻ version 3", step_s=0.2)
    monitor.wait_counter("agent_worker", "w1", "updates", 50)
    assert (ckpt / "DONE.json").is_file()

    # The consumers first, the producers last, each while the rest still run at full speed.
    timings = {}
    for name in ("recorder", "agent_worker_2", "target_averager", "replay", "env_worker",
                 "agent_worker"):
        timings[name] = stop_and_time(services, monitor, procs[name])
    print({name: (round(a, 2), round(b, 2)) for name, (a, b) in timings.items()})
    for name, (stop_s, token_s) in timings.items():
        assert stop_s <= STOP_WITHIN_S, (name, timings)
        assert token_s <= TOKEN_AFTER_EXIT_S, (name, timings)

    done = json.loads((ckpt / "DONE.json").read_text())  # complete: it names a loadable table
    table = ckpt / done["file"]
    assert table.is_file() and done["inserts"] > 0
    assert sorted(p.name for p in ckpt.glob("replay-*.npz")) == [done["file"]]
    assert (run_dir / "target.pt").is_file()
    assert torch.load(run_dir / "target.pt")["version"] >= 3
    assert len((run_dir / "metrics.jsonl").read_text().splitlines()) >= 1
    assert half_written(ckpt, run_dir) == []


def test_mapf_up_stops_within_5_s_of_sigterm(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    proc = start_training(tmp_path, out, run)  # tiny, two agent workers, training
    try:
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(30)
        took = time.monotonic() - t0
        print(f"mapf up stopped in {took:.2f}s")
        assert rc == 0, (tmp_path / "up.log").read_text()[-3000:]
        assert took <= STOP_WITHIN_S, f"mapf up took {took:.1f}s to stop"
        assert_no_children(out, run)
        assert (out / "checkpoint" / "replay" / "DONE.json").is_file()
        assert half_written(out) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
