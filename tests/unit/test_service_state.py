"""The services' resume state files: exact round trips, refusals that name the file, atomicity."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mapf.cli import build_parser
from mapf.commands import up_resume
from mapf.commands.up_plan import make_plan
from mapf.learn.presets import TrainConfig, get_preset
from mapf.learn.runner import LocalRunner, net_spec
from mapf.learn.team import SlotTeam
from mapf.service_state import (
    env_state_path,
    has_state,
    load_json_state,
    read_run_state,
    save_json_state,
    save_torch_atomic,
    target_state_path,
)
from services.agent_worker import state as saved


def _cfg(**kw: object) -> TrainConfig:
    base = dict(episodes=6, min_replay=50, target_every=30, slots=3, hidden=(16,), batch_size=8)
    return get_preset("tiny").model_copy(update={**base, **kw})


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """Equal all the way down, tensors bit for bit."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype, where
        assert torch.equal(a.cpu(), b.cpu()), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (where, set(a) ^ set(b))
        for k in a:
            assert_same(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, (where, a, b)


def test_agent_state_round_trip_is_exact(tmp_path: Path) -> None:
    runner = LocalRunner(_cfg())
    for _ in range(3):  # trained slots, Adam moments, a θ⁻ round or more
        runner.run_episode()
    team, rng = runner.team, np.random.default_rng(5)
    assert isinstance(team, SlotTeam)
    rng.random(3)
    assert team.learner.n_updates > 0 and team.target_version > 0
    path = tmp_path / "agent-w.pt"
    saved.save(path, team, rng, worker="w", team_id="0", last_round=7, credit=1.5)
    assert [p.name for p in tmp_path.iterdir()] == ["agent-w.pt"]  # no temp file left

    fresh, fresh_rng = SlotTeam(runner.cfg, net_spec(runner.cfg), 3), np.random.default_rng(0)
    got = saved.restore(path, fresh, fresh_rng, team_id="0")
    assert (got.last_round, got.credit, got.updates) == (7, 1.5, team.learner.n_updates)
    assert_same(team.state_dict(), fresh.state_dict())
    assert fresh.target_version == team.target_version
    assert np.array_equal(rng.random(4), fresh_rng.random(4))
    # Saved again, the file holds the same state: what a resume with nothing to do leaves.
    again = tmp_path / "again.pt"
    saved.save(again, fresh, np.random.default_rng(0), worker="w", team_id="0", last_round=7,
               credit=1.5)
    assert_same(torch.load(path)["team_state"], torch.load(again)["team_state"])


def test_agent_state_of_another_shape_is_refused_naming_the_file(tmp_path: Path) -> None:
    cfg = _cfg()
    path = tmp_path / "agent-w.pt"
    saved.save(path, SlotTeam(cfg, net_spec(cfg), 3), np.random.default_rng(0), worker="w",
               team_id="0", last_round=None, credit=0.0)
    with pytest.raises(saved.StateMismatch, match=r"agent-w\.pt.*3 slots.*has 2"):
        saved.restore(path, SlotTeam(cfg, net_spec(cfg), 2), np.random.default_rng(0),
                      team_id="0")
    wide = cfg.model_copy(update={"hidden": (32,)})
    with pytest.raises(saved.StateMismatch, match="network"):
        saved.restore(path, SlotTeam(wide, net_spec(wide), 3), np.random.default_rng(0),
                      team_id="0")
    with pytest.raises(saved.StateMismatch, match="team"):
        saved.restore(path, SlotTeam(cfg, net_spec(cfg), 3), np.random.default_rng(0),
                      team_id="1")
    got = saved.restore(path, SlotTeam(cfg, net_spec(cfg), 3), np.random.default_rng(0),
                        team_id="0")
    assert got.last_round is None


def test_env_state_continues_the_rngs_and_sums_over_envs(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    rng.integers(0, 9, 5)
    for env, (episode, step) in {"env-0": (4, 160), "env-1": (3, 90)}.items():
        save_json_state(env_state_path(tmp_path, env), {
            "env_id": env, "episode": episode, "global_step": step,
            "rng": rng.bit_generator.state, "world_rng": rng.bit_generator.state,
        })
    back = np.random.default_rng(0)
    back.bit_generator.state = load_json_state(env_state_path(tmp_path, "env-0"))["rng"]
    assert np.array_equal(back.integers(0, 1 << 30, 8), rng.integers(0, 1 << 30, 8))
    save_torch_atomic(target_state_path(tmp_path, "0"), {"format": 1, "version": 6})
    state = read_run_state(tmp_path)
    assert (state.episodes, state.env_steps, state.target_version, state.files) == (7, 250, 6, 3)
    assert has_state(tmp_path) and not has_state(tmp_path / "none")


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path: Path) -> None:
    path = tmp_path / "target-0.pt"
    save_torch_atomic(path, {"format": 1, "version": 1})
    with pytest.raises(Exception):  # noqa: B017 (whatever pickle raises)
        save_torch_atomic(path, {"format": 1, "lock": threading.Lock()})
    assert torch.load(path)["version"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["target-0.pt"]


def _up(*args: str) -> Any:
    return build_parser().parse_args(["up", *args])


def _up_run(out: Path, **extra: Any) -> None:
    """A run directory as `mapf up --preset tiny` leaves it, with one env's state file."""
    out.mkdir(parents=True)
    plan = make_plan(_up("--preset", "tiny", "--out", str(out), "--run", "r1"))
    services = {s.id: s.service for s in plan.services}
    (out / "settings.json").write_text(json.dumps({
        "config": plan.cfg.model_dump(mode="json"), "runner": "up", "run": "r1",
        "services": services, **extra,
    }))
    save_json_state(env_state_path(up_resume.state_dir(out), "env-0"), {
        "env_id": "env-0", "episode": 5, "global_step": 200, "rng": {}, "world_rng": {},
    })
    lines = [{"episode": i, "env_episode": i, "env_steps": 40 * i, "updates": 9 * i}
             for i in range(1, 5)] + [{"episode": 4, "zero_shot/x": 0.5}]
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))


def test_resume_keeps_the_runs_settings_and_refuses_changes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _up_run(out)
    plan = make_plan(_up("--resume", str(out), "--episodes", "9"))
    assert plan.resume and plan.keys.run == "r1" and plan.cfg.name == "tiny"
    assert plan.cfg.episodes == 9 and plan.out == out
    env = {s.id: s.env for s in plan.services}
    state = str(up_resume.state_dir(out))
    for sid in ("target_averager", "agent_worker-0", "agent_worker-1", "env_worker-0"):
        assert env[sid]["MAPF_STATE_DIR"] == state, sid
    assert env["env_worker-0"]["MAPF_MAX_EPISODES"] == "9"  # the run's total
    at = up_resume.where_it_stopped(out)  # the env ran one more than metrics.jsonl saw
    assert (at.episodes, at.env_steps, at.updates, at.target_version) == (5, 200, 36, -1)
    for bad in (["--set", "lr=1"], ["--seed", "3"], ["--preset", "small"], ["--run", "r2"],
                ["--agent-workers", "3"]):
        with pytest.raises(ValueError, match="--resume"):
            make_plan(_up("--resume", str(out), *bad))


def test_a_fresh_run_into_saved_state_points_at_resume(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _up_run(out)
    with pytest.raises(ValueError, match="mapf up --resume"):
        make_plan(_up("--preset", "tiny", "--out", str(out)))


def test_resume_of_what_is_not_an_up_run_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no settings.json"):
        make_plan(_up("--resume", str(tmp_path)))
    (tmp_path / "settings.json").write_text(json.dumps({"runner": "local", "config": {}}))
    with pytest.raises(ValueError, match="train --local --resume"):
        make_plan(_up("--resume", str(tmp_path)))
