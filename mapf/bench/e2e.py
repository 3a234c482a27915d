"""End to end: env-steps/s of `mapf up` (services over zenoh) against `mapf train --local`."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from mapf.bench.report import sig
from mapf.rundir import read_metrics
from mapf.wire.session import free_tcp_endpoint

ROOT = Path(__file__).resolve().parents[2]  # the repository (mapf/bench/ is two below)


def steady_rates(run_dir: Path) -> dict[str, float]:
    """env-steps/s between the first episode that trained and the last.

    Measured on the run's own records (env_steps, updates, wall_s), so start-up (imports,
    router, services joining) and the replay's warm-up before the first update are left out
    of both runners alike.
    """
    recs = read_metrics(run_dir)
    trained = [r for r in recs if r.get("updates", 0) > 0]
    if len(trained) < 2:
        raise RuntimeError(f"{run_dir}: fewer than 2 training episodes (got {len(trained)})")
    a, b = trained[0], trained[-1]
    steps, wall = b["env_steps"] - a["env_steps"], b["wall_s"] - a["wall_s"]
    return {"env_steps_per_s": steps / wall, "episodes": float(len(recs)),
            "env_steps": float(b["env_steps"])}


def one_run(
    kind: str, preset: str, minutes: float, extra: list[str], out: Path
) -> dict[str, float]:
    """`mapf train --local` or `mapf up` for `minutes`, no final evaluation; its steady rates."""
    cmd = [sys.executable, "-m", "mapf.cli"]
    if kind == "local":
        cmd += ["train", "--local"]
    else:
        cmd += ["up", "--listen", free_tcp_endpoint()]
    cmd += ["--preset", preset, "--minutes", str(minutes), "--no-eval", "--out", str(out), *extra]
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stderr[-3000:]}")
    rates = steady_rates(out)
    rates["update_fraction"] = update_fraction(out / "logs" / "counters.json")
    return rates


def update_fraction(counters: Path) -> float:
    """Of the updates the env steps paid for, the slot-weighted share agent workers ran.

    An agent worker that falls behind the env skips updates (counted) rather than stalling
    it; the in-process runner never skips (1.0).
    """
    if not counters.exists():  # `train --local` writes no service counters
        return 1.0
    data = json.loads(counters.read_text())
    done = paid = 0.0
    for name, c in data.items():
        if name.startswith("agent_worker/"):
            slots = float(c.get("slots", 1))
            done += slots * float(c.get("updates", 0))
            paid += slots * (float(c.get("updates", 0)) + float(c.get("updates_skipped", 0)))
    return done / paid if paid else 0.0


def run(preset: str, minutes: float, repeats: int, local_threads: int,
        agent_workers: int, agent_threads: int) -> dict[str, Any]:
    """Alternating runs of each (in-process first), medians, and the ratio up / local."""
    local: list[dict[str, float]] = []
    dist: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="mapf-bench-e2e-") as tmp:
        for r in range(repeats):
            local.append(one_run("local", preset, minutes, ["--threads", str(local_threads)],
                                 Path(tmp) / f"local-{r}"))
            dist.append(one_run("up", preset, minutes,
                                ["--agent-workers", str(agent_workers),
                                 "--agent-threads", str(agent_threads)], Path(tmp) / f"up-{r}"))
            print(f"round {r + 1}/{repeats}: local {local[-1]}, up {dist[-1]}",
                  file=sys.stderr, flush=True)
    lmed = statistics.median(x["env_steps_per_s"] for x in local)
    dmed = statistics.median(x["env_steps_per_s"] for x in dist)
    return {
        "bench": "e2e", "preset": preset, "minutes": minutes, "repeats": repeats,
        "agent_workers": agent_workers, "agent_threads": agent_threads,
        "local_threads": local_threads,
        "env_steps_per_s": round(dmed, 2), "baseline_env_steps_per_s": round(lmed, 2),
        "update_fraction": round(statistics.median(x["update_fraction"] for x in dist), 3),
        "ratio": sig(dmed / lmed),
    }
