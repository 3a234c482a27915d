"""`mapf chaos` on `tiny`: an agent worker, the replay and the router SIGKILLed mid-run; the run
finishes by itself, every killed service is restarted and back, training goes on after the last
fault, the final evaluation runs, and the run directory states each fault and each loss."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import pytest

from tests.system.test_up import ROOT, procs_of_run

pytestmark = pytest.mark.slow


def jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_a_chaos_run_survives_one_fault_of_each_kind(tmp_path: Path) -> None:
    run = f"chaos-{uuid.uuid4().hex[:8]}"
    out = tmp_path / run
    t0 = time.monotonic()
    # 90 s of training, faults between 20 s and 70 s, ≥ 12 s apart; the episode count is set
    # high so the time budget ends the run; two held-out episodes keep the evaluation short.
    done = subprocess.run(
        [sys.executable, "-m", "mapf.cli", "chaos", "--preset", "tiny", "--minutes", "1.5",
         "--faults", "3", "--margin-s", "20", "--gap-s", "12", "--seed", "1", "--out", str(out),
         "--set", "episodes=100000", "--set", "eval_episodes=2"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    took = time.monotonic() - t0
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-3000:]

    events = jsonl(out / "chaos.jsonl")
    faults = [e for e in events if e["event"] == "fault"]
    assert sorted(f["kind"] for f in faults) == ["agent_worker", "replay", "router"]
    back = {e["n"]: e for e in events if e["event"] == "back"}
    assert set(back) == {f["n"] for f in faults}, events  # each target came back
    resumed = {e["n"] for e in events if e["event"] == "resumed"}
    assert resumed == {f["n"] for f in faults}, events  # episodes ended after each fault

    # Each killed service was restarted by `mapf up` (its record), with a new pid, and back.
    restarts = jsonl(out / "logs" / "restarts.jsonl")
    for f in faults:
        if f["kind"] == "router":
            assert back[f["n"]]["pid"] != f["pid"]
            continue
        mine = [r for r in restarts if r["id"] == f["target"]]
        assert [r["event"] for r in mine] == ["died", "restarted", "back"], restarts
        assert mine[0]["pid"] == f["pid"] and mine[0]["how"] == "was killed by SIGKILL"
        assert mine[1]["pid"] == mine[2]["pid"] == back[f["n"]]["pid"] != f["pid"]

    summary = json.loads((out / "chaos.json").read_text())
    assert summary["up_exit_code"] == 0 and summary["faults_done"] == 3
    assert summary["faults_back"] == 3 and summary["down_at_end"] == []
    assert sorted(summary["restarts"]) == sorted(f["target"] for f in faults
                                                 if f["kind"] != "router")
    assert summary["env_steps"] > summary["env_steps_at_last_fault"] > 0  # it went on
    losses = summary["losses"]["total"]
    assert losses.get("seq_gaps", 0) > 0, losses  # what the faults cost is counted
    completion = summary["completion"]
    assert completion is not None and 0.0 <= completion["random"] <= 1.0  # evaluation ran
    assert (out / "eval" / "summary.json").is_file()
    assert not procs_of_run(run), "services left running"
    print(f"chaos tiny 1.5 min in {took:.0f}s: faults "
          + ", ".join(f"{f['target']}@{f['at_s']}s down {back[f['n']]['down_s']}s"
                      for f in faults)
          + f"; restarts {summary['restarts']}; env steps {summary['env_steps_at_last_fault']}"
          f" at the last fault, {summary['env_steps']} at the end; losses {losses}; "
          f"completion {completion}")
