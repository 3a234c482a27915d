"""The recorder writes a run directory (metrics.jsonl, target.pt) that `mapf eval` reads."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

from mapf.wire.keys import AGENT_WORKER
from tests.integration.services_helpers import ROOT, Monitor, Services, wait_until

pytestmark = pytest.mark.slow


def test_recorder_writes_a_run_dir_that_eval_reads(services: Services, monitor: Monitor) -> None:
    run_dir = services.tmp / "recorded"
    rec = services.start("recorder", "rec", run_dir=run_dir, target_every_s=1)
    services.start("replay", "rep")
    services.start("target_averager", "avg")
    services.start("agent_worker", "w1")
    monitor.wait_alive(AGENT_WORKER, "w1")
    services.start("env_worker", "env1", action_deadline_s=5)
    metrics = run_dir / "metrics.jsonl"

    def episodes() -> list[dict[str, object]]:
        text = metrics.read_text() if metrics.exists() else ""
        return [json.loads(line) for line in text.splitlines() if line.strip()]

    wait_until(lambda: len(episodes()) >= 5, 180, "5 recorded episodes", step_s=0.5)
    wait_until(lambda: (run_dir / "target.pt").exists() and torch.load(
        run_dir / "target.pt", weights_only=False)["version"] >= 1, 120, "θ⁻ v1 in target.pt",
        step_s=0.5)
    recs = episodes()
    assert [r["episode"] for r in recs] == list(range(1, len(recs) + 1))
    assert all(0 <= float(str(r["completion"])) <= 1 for r in recs)
    assert json.loads((run_dir / "settings.json").read_text())["config"]["name"] == "tiny"
    assert services.stop(rec) == 0
    assert (run_dir / "counters.json").exists()
    done = subprocess.run([sys.executable, "-m", "mapf.cli", "eval", str(run_dir), "--episodes",
                           "2", "--json", str(run_dir / "e.json")], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert 0 <= json.loads((run_dir / "e.json").read_text())["completion"] <= 1
