"""`mapf up --teams 2`: two teams share one world, each with its own replay, averager and agent
workers; each team's transitions reach only its own table, and each team has its own θ⁻."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from mapf.wire.session import free_tcp_endpoint
from tests.system.test_up import assert_no_children, mapf, metrics_lines, run_id


@pytest.mark.slow
def test_two_teams_train_through_the_services(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    # No final evaluation: it is train --local's code; `mapf eval` below loads both θ⁻.
    done = mapf("up", "--preset", "tiny", "--teams", "2", "--agent-workers", "1",
                "--minutes", "1", "--out", str(out), "--listen", free_tcp_endpoint(),
                "--run", run, "--no-eval", timeout=240)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]

    records = [json.loads(line) for line in metrics_lines(out)]
    assert records, "no episode lines"
    for r in records:  # each team's completion and reward, as `train --local` writes them
        assert len(r["team_completion"]) == 2 and len(r["team_reward_per_agent"]) == 2
        assert all(0.0 <= c <= 1.0 for c in r["team_completion"])
        assert not any(k.startswith("team0_") for k in r)

    counters = json.loads((out / "logs" / "counters.json").read_text())
    pushed = [counters[f"agent_worker/agent_worker{s}-0"]["transitions_pushed"]
              for s in ("", "-team1")]
    inserted = [counters[f"replay/replay{s}"]["transitions_inserted"] for s in ("", "-team1")]
    for t in range(2):  # team t's table holds team t's transitions, and no one else's
        assert 0 < inserted[t] <= pushed[t], (t, inserted, pushed)
        assert inserted[t] >= 0.9 * pushed[t], (t, inserted, pushed)
    for name in ("replay/replay", "replay/replay-team1"):
        assert not any("wrong_team" in k and v for k, v in counters[name].items()), name
    averagers = [counters[f"target_averager/target_averager{s}"] for s in ("", "-team1")]
    logs = "".join((out / "logs" / f"{n}.log").read_text()[-1500:] for n in (
        "target_averager-team1", "agent_worker-team1-0"))
    logs += json.dumps({w: counters[f"agent_worker/{w}"].get("weights_unmatched")
                        for w in ("agent_worker-0", "agent_worker-team1-0")})
    assert all(a["version"] >= 1 for a in averagers), (averagers, logs)
    # Each averager waits only for its own team's worker: rounds close when its weights come,
    # not by the deadline (waiting for the other team's worker closed every one by it).
    for a in averagers:
        assert a["rounds_by_deadline"] * 2 < a["rounds_closed"], (averagers, logs)

    target = torch.load(out / "target.pt")
    flats = target["team_flats"]
    assert len(flats) == 2 and torch.equal(target["flat"], flats[0])
    assert not torch.equal(flats[0], flats[1])  # each team learned on its own transitions
    assert (out / "checkpoint" / "replay1" / "DONE.json").is_file()
    assert_no_children(out, run)

    summary = tmp_path / "out.json"
    ev = mapf("eval", str(out), "--episodes", "2", "--json", str(summary))
    assert ev.returncode == 0, ev.stderr
    result = json.loads(summary.read_text())
    assert result["teams"] == 2 and len(result["team_completion"]) == 2
