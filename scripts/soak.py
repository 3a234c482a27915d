"""Soak: a long `mapf up`, watched from outside: every process's RSS, env-step latency, losses.

    .venv/bin/python scripts/soak.py [--minutes 30] [--warmup 5] [--sample-s 30] [--out RUN]
        [--preset small] [-- MORE mapf up ARGUMENTS]

With `small` (the default), ≥ 100 bodies an episode: 46–48 grids at 5–6 % goals. Writes
RUN/soak.jsonl (a line per sample: minute, RSS in MB of each process in RUN/logs/pids.json,
the env worker's step latency gauges, every loss counter of every service) and RUN/soak.json
(RSS at the end of the warm-up and at the end, p99 env-step latency, how much each loss
counter grew after the warm-up), and prints the summary. Not part of `.ci/run` (it takes
its --minutes).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mapf.wire.codec import decode
from mapf.wire.keys import Keys
from mapf.wire.messages import MetricsMsg
from mapf.wire.pubsub import BoundedSubscriber
from mapf.wire.session import free_tcp_endpoint, open_session
from mapf.wire.settings import ZenohSettings

ROOT = Path(__file__).resolve().parents[1]
BODIES = ["--set", "size_min=46", "--set", "density_min=0.05"]
# Counters that only grow when something is lost, late or refused.
LOSS = ("queue_dropped.", "seq_gaps", "seq_stale", "rejected", "missing_actions", "stale_acts",
        "stale_weights", "transitions_discarded", "sample_no_reply", "target_fetch_failed")


def rss_mb(pid: int) -> float | None:
    """The resident set of `pid` in MB, None if it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    return next((int(line.split()[1]) / 1024 for line in status.splitlines()
                 if line.startswith("VmRSS")), None)


def take_sample(run_dir: Path, latest: dict[str, MetricsMsg], minute: float) -> dict[str, Any]:
    """RSS of every process `mapf up` started (its logs/pids.json), the env worker's step
    latency, every loss counter."""
    pids_file = run_dir / "logs" / "pids.json"
    pids = json.loads(pids_file.read_text()) if pids_file.is_file() else {}
    rss = {name: mb for name, pid in pids.items() if (mb := rss_mb(int(pid))) is not None}
    env = next((m.counters for k, m in latest.items() if k.startswith("env_worker")), {})
    return {"minute": round(minute, 2), "rss_mb": rss,
            "step_ms": {k: v for k, v in env.items() if k.startswith("step_ms")},
            "losses": losses(latest)}


def losses(latest: dict[str, MetricsMsg]) -> dict[str, float]:
    return {f"{who}:{k}": v for who, m in latest.items() for k, v in m.counters.items()
            if k.startswith(LOSS) and isinstance(v, (int, float))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--warmup", type=float, default=5.0, help="minutes before the baseline")
    p.add_argument("--sample-s", type=float, default=30.0)
    p.add_argument("--preset", default="small")
    p.add_argument("--out", type=Path, default=ROOT / "runs" / f"soak-{time.strftime('%m%d-%H%M')}")
    p.add_argument("extra", nargs="*", help="more `mapf up` arguments (after --)")
    a = p.parse_args()
    endpoint, run = free_tcp_endpoint(), f"soak-{os.getpid()}"
    up = subprocess.Popen(
        [sys.executable, "-m", "mapf.cli", "up", "--preset", a.preset, "--minutes", str(a.minutes),
         "--out", str(a.out), "--listen", endpoint, "--run", run, "--no-eval",
         "--zero-shot-every", "0", *(BODIES if a.preset == "small" else []), *a.extra],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(5)  # the router first: `mapf up` opens it before the services
    session = open_session(ZenohSettings(mode="client", connect=[endpoint]), timeout_s=60)
    metrics = BoundedSubscriber(session, Keys(run).all_metrics(), maxsize=100_000)
    latest: dict[str, MetricsMsg] = {}
    samples: list[dict[str, Any]] = []
    t0 = time.monotonic()
    a.out.mkdir(parents=True, exist_ok=True)
    try:
        with (a.out / "soak.jsonl").open("w") as log:
            while up.poll() is None:
                time.sleep(a.sample_s)
                for r in metrics.drain():
                    m = decode(MetricsMsg, r.payload)
                    latest[f"{m.service}/{m.id}"] = m
                sample = take_sample(a.out, latest, (time.monotonic() - t0) / 60)
                samples.append(sample)
                log.write(json.dumps(sample) + "\n")
                log.flush()
                print(f"{sample['minute']:6.1f} min  RSS {sum(sample['rss_mb'].values()):7.0f} MB  "
                      f"step p99 {sample['step_ms'].get('step_ms_p99', '-')} ms", flush=True)
    except KeyboardInterrupt:
        up.send_signal(signal.SIGTERM)
    up.wait()
    session.close()
    summary = summarize(samples, a.warmup)
    (a.out / "soak.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0 if up.returncode == 0 else 1


def summarize(samples: list[dict[str, Any]], warmup: float) -> dict[str, Any]:
    """RSS after the warm-up and at the end per process, p99 step latency, loss growth."""
    # Samples with every process up: not the start, nor the shutdown at the end.
    full = max((len(s["rss_mb"]) for s in samples), default=0)
    after = [s for s in samples if s["minute"] >= warmup and len(s["rss_mb"]) == full]
    if not after:
        return {"error": f"no sample after {warmup} minutes with all {full} processes up"}
    first, last = after[0], after[-1]
    p99 = sorted(s["step_ms"].get("step_ms_p99", 0.0) for s in after)
    return {
        "minutes": last["minute"], "warmup_minutes": warmup,
        "rss_mb": {k: [round(first["rss_mb"].get(k, 0.0), 1), round(v, 1)]
                   for k, v in last["rss_mb"].items()},
        "step_ms_p99_median": p99[len(p99) // 2], "step_ms_p99_max": p99[-1],
        "loss_growth_after_warmup": {k: v - first["losses"].get(k, 0)
                                     for k, v in last["losses"].items()
                                     if v != first["losses"].get(k, 0)},
    }


if __name__ == "__main__":
    sys.exit(main())
