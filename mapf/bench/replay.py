"""Replay over zenoh: the replay service's insert and sample rates against the bare ReplayTable."""

from __future__ import annotations

import statistics
import sys
import time
import uuid
from typing import Any

import numpy as np

from mapf.bench.report import sig
from mapf.bench.services import ServiceProcess
from mapf.learn.presets import get_preset
from mapf.learn.replay import PackedBatch, ReplayTable
from mapf.learn.world_setup import feature_count, spatial_shape
from mapf.wire.codec import decode
from mapf.wire.inflight import InFlightQuery
from mapf.wire.keys import Keys
from mapf.wire.messages import PackedArrays, ReplayInfo, SampleReply, TransitionsMsg
from mapf.wire.pubsub import Publishers, query
from mapf.wire.seq import Stamper
from mapf.wire.session import Router, open_session
from mapf.wire.settings import ZenohSettings


def random_batch(
    rng: np.random.Generator, n: int, shape: tuple[int, ...], n_features: int
) -> PackedBatch:
    """n transitions of random content in the wire form (bit-packed s and s′)."""
    from mapf.learn.replay import TransitionBatch

    return TransitionBatch(
        spatial=rng.random((n, *shape)) < 0.2,
        features=rng.random((n, n_features), dtype=np.float32),
        actions=rng.integers(0, 5, n),
        rewards=rng.random(n, dtype=np.float32),
        next_spatial=rng.random((n, *shape)) < 0.2,
        next_features=rng.random((n, n_features), dtype=np.float32),
        dones=rng.random(n) < 0.05,
    ).pack()


def in_process(batch: PackedBatch, shape: tuple[int, ...], messages: int, n_sample: int,
               samples: int, capacity: int) -> dict[str, float]:
    """The baseline: the same table, inserts and samples called directly (no wire, no codec)."""
    table = ReplayTable(capacity, shape, batch.features.shape[1])
    for _ in range(messages):  # warm-up: the ring's pages are touched once, as in steady state
        table.insert_packed(batch)
    t0 = time.perf_counter()
    for _ in range(messages):
        table.insert_packed(batch)
    t1 = time.perf_counter()
    for _ in range(samples):
        table.sample_packed(n_sample)
    t2 = time.perf_counter()
    return {"insert_per_s": messages * len(batch) / (t1 - t0),
            "sample_per_s": samples * n_sample / (t2 - t1)}


def info(session: Any, key: str) -> ReplayInfo | None:
    for r in query(session, key, timeout_s=2.0):
        if r.kind == "reply":
            return decode(ReplayInfo, r.payload)
    return None


def over_zenoh(batch: PackedBatch, shape: tuple[int, ...], messages: int, n_sample: int,
               samples: int, capacity: int, in_flight: int) -> dict[str, float]:
    """A router, the real replay service, and this process as the agent workers."""
    keys = Keys(f"bench-{uuid.uuid4().hex[:6]}")
    team = "0"
    with Router() as router:
        proc = ServiceProcess("replay", router.endpoint, keys.run, {
            "MAPF_PRESET": "small", "MAPF_CAPACITY": str(capacity), "MAPF_MIN_SIZE": "1",
            "MAPF_MAX_SAMPLE": str(n_sample), "MAPF_INSERT_QUEUE": "65536",
        })
        session = open_session(ZenohSettings(mode="client", connect=[router.endpoint]),
                               timeout_s=10)
        try:
            return _measure(session, keys, team, proc, batch, shape, messages, n_sample,
                            samples, in_flight)
        finally:
            session.close()
            proc.close()


def _measure(session: Any, keys: Keys, team: str, proc: ServiceProcess, batch: PackedBatch,
             shape: tuple[int, ...], messages: int, n_sample: int, samples: int,
             in_flight: int) -> dict[str, float]:
    info_key = keys.replay_info(team)
    deadline = time.monotonic() + 120
    while (got := info(session, info_key)) is None:
        if proc.popen.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"replay service did not come up:\n{proc.failure()}")
    key, pubs, stamper = keys.replay_insert(team), Publishers(session), Stamper("bench")
    arrays = PackedArrays.of(batch)
    n = len(batch)

    def insert_all(start_inserts: int) -> tuple[float, int]:
        t0 = time.perf_counter()
        for i in range(messages):  # encoded one by one, as an agent worker does each env step
            pubs.publish(key, TransitionsMsg(**stamper.stamp(key), team=team, env="bench",
                                             episode=0, step=i, global_step=i,
                                             spatial_shape=shape, batch=arrays))
        target = start_inserts + messages * n
        now: ReplayInfo | None = None
        while (now := info(session, info_key)) is not None and now.inserts < target:
            if time.perf_counter() - t0 > 120:
                break
            time.sleep(0.002)
        return time.perf_counter() - t0, (now.inserts if now is not None else 0) - start_inserts

    _, warm = insert_all(got.inserts)  # warm-up: the service's ring is touched once
    seconds, inserted = insert_all(got.inserts + warm)
    pubs.close()

    selector = f"{keys.replay_sample(team)}?n={n_sample}"
    flights = [InFlightQuery(session) for _ in range(in_flight)]
    received, sent = 0, 0
    t2 = time.perf_counter()
    while received < samples * n_sample and time.perf_counter() - t2 < 120:
        for f in flights:
            res = f.result()
            if res is not None:
                for r in res:
                    if r.kind == "reply":
                        msg = decode(SampleReply, r.payload)  # validated, as a worker does
                        received += len(msg.batch) if msg.batch is not None else 0
            if not f.busy and sent < samples:
                f.start(selector, timeout_s=5.0)
                sent += 1
        time.sleep(0.0002)
    t3 = time.perf_counter()
    return {"insert_per_s": inserted / seconds, "sample_per_s": received / (t3 - t2),
            "inserted": inserted, "lost": 2 * messages * n - inserted - warm}


def run(batch: int, messages: int, n_sample: int, samples: int, in_flight: int,
        repeats: int, seed: int = 0) -> dict[str, Any]:
    """Median rates of `repeats` rounds of each, and their ratios (zenoh / in-process)."""
    cfg = get_preset("small")
    shape = spatial_shape(cfg)
    packed = random_batch(np.random.default_rng(seed), batch, shape, feature_count(cfg))
    capacity = max(messages * batch, n_sample)
    base, wire = [], []
    for r in range(repeats):
        base.append(in_process(packed, shape, messages, n_sample, samples, capacity))
        wire.append(over_zenoh(packed, shape, messages, n_sample, samples, capacity, in_flight))
        print(f"round {r + 1}/{repeats}: in-process {base[-1]}, zenoh {wire[-1]}",
              file=sys.stderr, flush=True)
    med = {k: statistics.median(x[k] for x in wire) for k in ("insert_per_s", "sample_per_s")}
    bmed = {k: statistics.median(x[k] for x in base) for k in ("insert_per_s", "sample_per_s")}
    insert_ratio = med["insert_per_s"] / bmed["insert_per_s"]
    sample_ratio = med["sample_per_s"] / bmed["sample_per_s"]
    return {
        "bench": "replay", "transitions_per_message": batch, "messages": messages,
        "sample_n": n_sample, "in_flight": in_flight, "repeats": repeats,
        "inserted_per_s": round(med["insert_per_s"]), "sampled_per_s": round(med["sample_per_s"]),
        "baseline_inserted_per_s": round(bmed["insert_per_s"]),
        "baseline_sampled_per_s": round(bmed["sample_per_s"]),
        "lost": sum(int(x["lost"]) for x in wire),
        "insert_ratio": sig(insert_ratio), "sample_ratio": sig(sample_ratio),
        "ratio": sig(min(insert_ratio, sample_ratio)),
    }
