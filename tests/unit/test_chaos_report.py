"""`mapf chaos`'s figures: losses over every process of a service, one record per fault."""

from __future__ import annotations

import json
from pathlib import Path

from mapf.commands.chaos_cmd import judge
from mapf.commands.chaos_report import join_faults, losses, progress


def test_losses_add_up_the_earlier_processes_of_a_restarted_service() -> None:
    counters = {
        "agent_worker/agent_worker-0": {"seq_gaps": 2, "updates": 50, "queue_dropped.obs": 1},
        "env_worker/env_worker-0": {"missing_actions": 30, "env_steps": 900, "episode": 4},
        "replay/replay": {"seq_gaps": 0, "size": 10},
        "mapf_up/monitor": {"seq_gaps": 1, "rejected": {"wrong_team": 2}, "episodes_logged": 4},
        "mapf_up/exit_codes": {"replay": 0},
        "mapf_up/restarts": {"restarts": {"agent_worker-0": 1}},
        "mapf_up/earlier_processes": {
            "agent_worker/agent_worker-0": [{"seq_gaps": 5, "updates": 40}]},
    }
    got = losses(counters)
    assert got["by_service"] == {
        "agent_worker/agent_worker-0": {"seq_gaps": 7, "queue_dropped.obs": 1},
        "env_worker/env_worker-0": {"missing_actions": 30},
        "mapf_up/monitor": {"seq_gaps": 1, "rejected.wrong_team": 2},
    }
    assert got["total"] == {"missing_actions": 30, "queue_dropped.obs": 1,
                            "rejected.wrong_team": 2, "seq_gaps": 8}


def test_each_fault_is_one_record_with_its_return() -> None:
    events = [
        {"event": "fault", "n": 1, "kind": "replay", "target": "replay", "pid": 10, "at_s": 61.0},
        {"event": "fault", "n": 2, "kind": "router", "target": "router", "pid": 11, "at_s": 90.0},
        {"event": "back", "n": 2, "pid": 12, "down_s": 4.0, "back_at_s": 94.1},
        {"event": "back", "n": 1, "pid": 13, "down_s": 7.5, "back_at_s": 68.5,
         "restarted_after_s": 1.2},
        {"event": "skipped", "n": 3, "kind": "agent_worker", "target": "agent_worker-1",
         "reason": "gone"},
    ]
    got = join_faults(events)
    assert [f["n"] for f in got] == [1, 2, 3]
    assert got[0]["pid"] == 10 and got[0]["back_pid"] == 13 and got[0]["down_s"] == 7.5
    assert got[1]["down_s"] == 4.0 and got[2]["skipped"] == "gone"


def test_progress_ignores_a_line_being_written(tmp_path: Path) -> None:
    lines = [json.dumps({"env_episode": 1, "episode": 1, "env_steps": 40}),
             json.dumps({"zero_shot/x150/completion": 0.1}),
             json.dumps({"env_episode": 2, "episode": 2, "env_steps": 80})]
    (tmp_path / "metrics.jsonl").write_text("\n".join(lines) + '\n{"env_episode": 3, "epi')
    assert progress(tmp_path) == (2, 80)
    assert progress(tmp_path / "none") == (0, 0)


def test_the_verdict_compares_held_out_completion_with_the_baseline() -> None:
    report = {"up_exit_code": 0, "completion": {"random": 0.80},
              "baseline": {"completion": {"random": 0.83}}}
    assert judge(report, 0.05) == 0 and report["delta_heldout"] == -0.03
    assert judge({**report, "baseline": {"completion": {"random": 0.9}}}, 0.05) == 1
    assert judge({"up_exit_code": 1}, None) == 1
    assert judge({"up_exit_code": 0}, None) == 0
    assert judge({"up_exit_code": 0, "completion": None, "baseline": {}}, 0.05) == 1
