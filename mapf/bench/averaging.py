"""One θ⁻ round over zenoh (workers' partial sums → averager → θ⁻ back) against in-process."""

from __future__ import annotations

import statistics
import time
import uuid
from typing import Any

import numpy as np
import torch

from mapf.bench.report import sig
from mapf.bench.services import ServiceProcess
from mapf.commands.up_plan import split_slots
from mapf.learn.ensemble import SlotEnsemble
from mapf.learn.presets import get_preset
from mapf.learn.runner import net_spec
from mapf.wire.arrays import crc32
from mapf.wire.codec import decode
from mapf.wire.keys import AGENT_WORKER, Keys
from mapf.wire.liveliness import declare_alive
from mapf.wire.messages import TargetMsg, WeightsMsg, WireSpec
from mapf.wire.pubsub import BoundedSubscriber, Publishers, query
from mapf.wire.seq import Stamper
from mapf.wire.session import Router, open_session
from mapf.wire.settings import ZenohSettings

TEAM = "0"


def in_process_ms(ensemble: SlotEnsemble, repeats: int) -> float:
    """The baseline: LocalRunner's θ⁻ = mean over every slot of one stacked ensemble."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ensemble.mean_flat()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def over_zenoh(preset: str, workers: int, slots: int, rounds: int) -> dict[str, Any]:
    """Median ms from the first worker's put of round r to θ⁻ version r arriving back."""
    cfg = get_preset(preset)
    spec = net_spec(cfg)
    wire_spec = WireSpec.of(spec)
    counts = split_slots(slots, workers)
    # Each simulated worker's Σθ over its slots, computed once from a real ensemble shard.
    shard = SlotEnsemble(spec, counts[0], seed=cfg.seed)
    t0 = time.perf_counter()
    theta = shard.sum_flat().detach().numpy().astype(np.float32)
    partial_sum_ms = (time.perf_counter() - t0) * 1e3
    keys = Keys(f"bench-{uuid.uuid4().hex[:6]}")
    with Router() as router:
        # No round may close by deadline here: every round must wait for all the workers.
        proc = ServiceProcess("target_averager", router.endpoint, keys.run,
                              {"MAPF_PRESET": preset, "MAPF_ROUND_DEADLINE_S": "30"})
        conf = ZenohSettings(mode="client", connect=[router.endpoint])
        sessions = [open_session(conf, timeout_s=10) for _ in range(workers + 1)]
        try:
            ids = [f"bench-w{i}" for i in range(workers)]
            # Presence and team membership, as an agent worker declares them.
            tokens = [declare_alive(s, key) for s, w in zip(sessions, ids, strict=False)
                      for key in (keys.alive(AGENT_WORKER, w), keys.member(TEAM, w))]
            target_sub = BoundedSubscriber(sessions[-1], keys.target(TEAM), maxsize=64)
            _wait_for_averager(sessions[-1], keys, proc)
            pubs = [Publishers(s) for s in sessions[:workers]]
            stamper = Stamper("bench")
            times = []
            for r in range(1, rounds + 1):
                msgs = [WeightsMsg(**stamper.stamp(keys.weights(TEAM, w)), team=TEAM, round=r,
                                   slot_count=c, theta_sum=theta, spec=wire_spec,
                                   checksum=crc32(theta)) for w, c in zip(ids, counts, strict=True)]
                start = time.perf_counter()
                for p, w, m in zip(pubs, ids, msgs, strict=True):
                    p.publish(keys.weights(TEAM, w), m)
                got = _wait_version(target_sub, r, timeout_s=30)
                times.append((time.perf_counter() - start) * 1e3)
                if sorted(got.contributors) != sorted(ids) or got.slot_count != slots:
                    raise RuntimeError(f"round {r}: contributors {got.contributors}")
            for p in pubs:
                p.close()
            for t in tokens:
                t.undeclare()
            target_sub.close()
        finally:
            for s in sessions:
                s.close()
            proc.close()
    return {"round_ms": statistics.median(times), "round_ms_max": max(times),
            "partial_sum_ms": partial_sum_ms, "params": spec.n_params,
            "weights_bytes": int(theta.nbytes)}


def _wait_for_averager(session: Any, keys: Keys, proc: ServiceProcess) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.popen.poll() is not None:
            raise RuntimeError(f"the averager exited with code {proc.popen.returncode}:\n"
                               f"{proc.failure()}")
        if any(r.kind == "reply" for r in query(session, keys.target(TEAM), timeout_s=1.0)):
            time.sleep(1.0)  # let it see every worker's liveliness token
            return
    raise RuntimeError("the averager did not come up within 120 s")


def _wait_version(sub: BoundedSubscriber, version: int, timeout_s: float) -> TargetMsg:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = sub.get(timeout=0.05)
        if r is not None:
            msg = decode(TargetMsg, r.payload)
            if msg.version >= version:
                return msg
    raise RuntimeError(f"θ⁻ version {version} never arrived")


def run(preset: str, workers: int, slots: int, rounds: int) -> dict[str, Any]:
    torch.set_num_threads(1)
    cfg = get_preset(preset)
    base = in_process_ms(SlotEnsemble(net_spec(cfg), slots, seed=cfg.seed), repeats=rounds)
    wire = over_zenoh(preset, workers, slots, rounds)
    return {
        "bench": "averaging", "preset": preset, "workers": workers, "slots": slots,
        "rounds": rounds, "round_ms": sig(wire["round_ms"]),
        "round_ms_max": sig(wire["round_ms_max"]),
        "worker_partial_sum_ms": sig(wire["partial_sum_ms"]),
        "params": wire["params"], "weights_bytes": wire["weights_bytes"],
        "baseline_in_process_ms": sig(base),
        "ratio": sig(wire["round_ms"] / base),
    }
