"""`mapf reproduce --budget smoke`: the whole grid runs, stops on SIGTERM and resumes."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mapf.commands.reproduce_plan import get_budget, plan

ROOT = Path(__file__).resolve().parents[2]


def reproduce(out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "mapf.cli", "reproduce", "--budget", "smoke",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def trains(log: Path) -> list[str]:
    return [line for line in log.read_text().splitlines() if line.startswith("$ mapf train")]


@pytest.mark.slow
def test_the_smoke_grid_runs_resumes_and_writes_every_figure(tmp_path: Path) -> None:
    out = tmp_path / "grid"
    jobs = plan(get_budget("smoke"))
    first = reproduce(out)
    deadline = time.monotonic() + 300
    while not list(out.glob("runs/*/heldout.json")):  # stop it once the first run is done
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()[0]
        time.sleep(0.2)
    stopped_at = time.monotonic()
    first.send_signal(signal.SIGTERM)
    text = first.communicate(timeout=60)[0]
    assert first.returncode == 130 and "resume" in text
    assert time.monotonic() - stopped_at < 30
    done_before = {p.parent.name for p in out.glob("runs/*/heldout.json")}
    assert (out / "RESULTS.md").is_file()  # a partial page at once

    second = reproduce(out)
    text = second.communicate(timeout=900)[0]
    assert second.returncode == 0, text
    for job in jobs:
        log = out / "runs" / job.name / "log.txt"
        runs = trains(log)
        assert 1 <= len(runs) <= 2, (job.name, runs)
        if job.name in done_before:
            assert len(runs) == 1  # finished work is never redone
        if len(runs) == 2:
            assert "--resume" in runs[1]
        held = json.loads((out / "runs" / job.name / "heldout.json").read_text())
        assert len(held["episode_rewards"]) == get_budget("smoke").held_out_episodes
    page = (out / "RESULTS.md").read_text()
    for figure in ("Fig. 4", "Figs. 5–8", "Fig. 9", "Fig. 10", "Ablations"):
        assert f"## {figure}" in page
    for png in ("fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10-mandala"):
        assert (out / f"{png}.png").stat().st_size > 1000, png
    fig4 = page.split("## Fig. 4")[1].split("##")[0]
    rows = [r for r in fig4.splitlines() if re.match(r"\| \d \|", r)]
    assert len(rows) == 2 and all(r.count("—") == (2 if r.startswith("| 1 |") else 0)
                                  for r in rows)
    fig9 = page.split("## Fig. 9")[1].split("##")[0]
    for policy in ("mapf-dqn", "centralised", "maddpg", "random", "greedy", "oracle"):
        row = next(r for r in fig9.splitlines() if r.startswith(f"| {policy} |"))
        assert re.search(r"\| \d\.\d{3} \|", row), row
