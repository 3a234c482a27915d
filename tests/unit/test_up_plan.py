"""`mapf up`'s plan before anything starts: services, their MAPF_* variables, cores, bad input."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest


def test_plan_splits_slots_and_passes_settings_as_mapf_variables(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mapf.cli import build_parser
    from mapf.commands.up_plan import make_plan
    from mapf.wire.session import SERVICE_RUNTIME

    monkeypatch.delenv("ZENOH_RUNTIME", raising=False)

    args = build_parser().parse_args([
        "up", "--preset", "tiny", "--agent-workers", "3", "--agent-threads", "2",
        "--env-workers", "2", "--out",
        str(tmp_path / "my run"), "--listen", "tcp/0.0.0.0:7500", "--set", "lr=0.002",
    ])
    plan = make_plan(args)
    assert plan.keys.run == "my-run" and plan.connect == "tcp/127.0.0.1:7500"
    by_id = {s.id: s for s in plan.services}
    assert set(by_id) == {"replay", "target_averager", "agent_worker-0", "agent_worker-1",
                          "agent_worker-2", "env_worker-0", "env_worker-1"}
    assert [by_id[f"agent_worker-{i}"].env["MAPF_SLOTS"] for i in range(3)] == ["3", "3", "2"]
    assert {by_id[f"agent_worker-{i}"].env["MAPF_TORCH_THREADS"] for i in range(3)} == {"2"}
    if len(os.sched_getaffinity(0)) < 6:  # 3 workers × 2 threads: not enough cores to pin
        assert not any("MAPF_CPUS" in s.env for s in plan.services)
    assert by_id["env_worker-1"].env["MAPF_MAX_EPISODES"] == "60"  # 120 episodes over 2 envs
    for s in plan.services:
        assert s.env["MAPF_SERVICE_ID"] == s.id and s.env["MAPF_RUN"] == "my-run"
        assert s.env["MAPF_ZENOH__CONNECT"] == "tcp/127.0.0.1:7500"
        assert s.env["MAPF_ZENOH__MODE"] == "peer"  # the default: direct links on loopback
        assert json.loads(s.env["MAPF_ZENOH__LISTEN"]) == ["tcp/127.0.0.1:0"]
        assert json.loads(s.env["MAPF_PRESET_OVERRIDES"]) == {"lr": 0.002}
        assert s.env["ZENOH_RUNTIME"] == SERVICE_RUNTIME


def test_a_users_zenoh_runtime_reaches_the_services_unchanged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mapf.cli import build_parser
    from mapf.commands.launcher import child_environment
    from mapf.commands.up_plan import make_plan

    monkeypatch.setenv("ZENOH_RUNTIME", "(rx: (worker_threads: 3))")
    args = build_parser().parse_args(["up", "--preset", "tiny", "--out", str(tmp_path)])
    for s in make_plan(args).services:
        assert child_environment(s.env)["ZENOH_RUNTIME"] == "(rx: (worker_threads: 3))"


def test_client_mode_sends_everything_through_the_router(tmp_path: Path) -> None:
    from mapf.cli import build_parser
    from mapf.commands.up_plan import make_plan

    args = build_parser().parse_args(
        ["up", "--preset", "tiny", "--zenoh-mode", "client", "--out", str(tmp_path)]
    )
    for s in make_plan(args).services:
        assert s.env["MAPF_ZENOH__MODE"] == "client" and "MAPF_ZENOH__LISTEN" not in s.env


@pytest.mark.parametrize("argv, cpus", [
    ([], ["1", "3"]),
    (["--agent-threads", "2"], ["1,3", "5,6"]),
    (["--agent-threads", "3"], [None, None]),  # 6 cores wanted, 4 there: the OS places them
    (["--no-pin"], [None, None]),
])
def test_plan_gives_each_agent_worker_its_own_cores(
    argv: list[str], cpus: list[str | None], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mapf.cli import build_parser
    from mapf.commands import up_plan

    monkeypatch.setattr(up_plan.os, "sched_getaffinity", lambda pid: {6, 1, 5, 3})
    args = build_parser().parse_args(
        ["up", "--preset", "tiny", "--agent-workers", "2", "--out", str(tmp_path), *argv]
    )
    plan = up_plan.make_plan(args)
    got = [s.env.get("MAPF_CPUS") for s in plan.services if s.service == "agent_worker"]
    assert got == cpus
    assert not any("MAPF_CPUS" in s.env for s in plan.services if s.service != "agent_worker")


def test_each_team_gets_its_own_replay_averager_and_agent_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mapf.cli import build_parser
    from mapf.commands import up_plan, up_resume

    monkeypatch.setattr(up_plan.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    args = build_parser().parse_args(["up", "--preset", "tiny", "--teams", "2",
                                      "--agent-workers", "2", "--out", str(tmp_path)])
    plan = up_plan.make_plan(args)
    team_of = {s.id: s.env["MAPF_TEAM"] for s in plan.services}
    assert team_of == {
        "replay": "0", "target_averager": "0", "agent_worker-0": "0", "agent_worker-1": "0",
        "replay-team1": "1", "target_averager-team1": "1", "agent_worker-team1-0": "1",
        "agent_worker-team1-1": "1", "env_worker-0": "0",
    }
    by_id = {s.id: s for s in plan.services}
    assert json.loads(by_id["env_worker-0"].env["MAPF_PRESET_OVERRIDES"])["teams"] == 2
    dirs = {by_id[r].env["MAPF_CHECKPOINT_DIR"] for r in ("replay", "replay-team1")}
    assert dirs == {str(up_resume.replay_dir(tmp_path, 0)), str(up_resume.replay_dir(tmp_path, 1))}
    assert len(dirs) == 2  # each team's replay checkpoints apart
    cpus = [s.env.get("MAPF_CPUS") for s in plan.services if s.service == "agent_worker"]
    assert cpus == ["0", "1", "2", "3"]  # four agent workers, a core each


@pytest.mark.parametrize("argv, message", [
    (["--agent-workers", "9"], "only 8 slots"),
    (["--listen", "localhost"], "expected an endpoint"),
    (["--listen", "tcp/127.0.0.1:0"], "give a port"),
    (["--set", "method=centralised", "--set", "k=2"], "train in process only"),
    (["--set", "central_replay=false"], "train in process only"),
    (["--teams", "6"], "teams"),
])
# Counts below 1 stop at parse time (tests/unit/test_cli_errors.py); these need the plan.
def test_bad_arguments_are_refused_before_anything_starts(
    argv: list[str], message: str, tmp_path: Path
) -> None:
    from mapf.cli import build_parser
    from mapf.commands.up_plan import make_plan

    args = build_parser().parse_args(["up", "--preset", "tiny", "--out", str(tmp_path), *argv])
    with pytest.raises(ValueError, match=message):
        make_plan(args)


def test_connect_joins_a_router_instead_of_starting_one(tmp_path: Path) -> None:
    from mapf.cli import build_parser
    from mapf.commands.up_plan import make_plan

    args = build_parser().parse_args(
        ["up", "--preset", "tiny", "--connect", "tcp/0.0.0.0:7600", "--out", str(tmp_path)])
    plan = make_plan(args)
    assert plan.listen is None and plan.connect == "tcp/127.0.0.1:7600"
    assert {s.env["MAPF_ZENOH__CONNECT"] for s in plan.services} == {"tcp/127.0.0.1:7600"}
    default = make_plan(build_parser().parse_args(["up", "--preset", "tiny", "--out",
                                                   str(tmp_path)]))
    assert default.listen == "tcp/127.0.0.1:7447" and default.connect == "tcp/127.0.0.1:7447"


@pytest.mark.parametrize("argv, message", [
    (["--connect", "tcp/127.0.0.1:7600", "--listen", "tcp/127.0.0.1:7601"], "give one of them"),
    (["--connect", "7600"], "--connect '7600': expected an endpoint"),
    (["--connect", "tcp/127.0.0.1:0"], "--connect: give a port"),
])
def test_bad_connect_arguments_are_refused(argv: list[str], message: str, tmp_path: Path) -> None:
    from mapf.cli import build_parser
    from mapf.commands.up_plan import make_plan

    args = build_parser().parse_args(["up", "--preset", "tiny", "--out", str(tmp_path), *argv])
    with pytest.raises(ValueError, match=message):
        make_plan(args)
