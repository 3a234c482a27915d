"""A whole `mapf up` run stopped and started again on its run directory: episode, env step, ε,
every slot's θ and optimizer state, θ⁻ and the replay continue where they stopped."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
import torch

from mapf.learn.schedule import linear_epsilon
from mapf.rundir import load_settings
from mapf.service_state import agent_state_path, env_state_path, target_state_path
from mapf.wire.session import free_tcp_endpoint
from tests.system.test_up import assert_no_children, mapf, metrics_lines, run_id
from tests.unit.test_service_state import assert_same

pytestmark = pytest.mark.slow
E1, E2 = 6, 12  # episodes of the first run, then the run's new total
AGENTS = ("agent_worker-0", "agent_worker-1")


def up(*args: str) -> tuple[str, float]:
    t0 = time.monotonic()
    done = mapf("up", "--listen", free_tcp_endpoint(), "--no-eval", *args, timeout=150)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done.stdout, time.monotonic() - t0


def episodes(out: Path) -> list[dict[str, Any]]:
    return [r for r in map(json.loads, metrics_lines(out)) if "env_episode" in r]


def counters(out: Path) -> dict[str, dict[str, Any]]:
    data: dict[str, dict[str, Any]] = json.loads((out / "logs" / "counters.json").read_text())
    return data


def snapshot(state: Path, run: str) -> dict[str, Any]:
    """Every state file, loaded: the env's JSON, each agent worker's and the averager's torch."""
    got: dict[str, Any] = {"env": json.loads(env_state_path(state, "env-0").read_text()),
                           "target": torch.load(target_state_path(state, "0"))}
    for a in AGENTS:
        got[a] = torch.load(agent_state_path(state, a))
    return got


def test_a_stopped_up_run_resumes_where_it_stopped(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    state = out / "checkpoint" / "services"
    # τ = 40 env steps: a θ⁻ round about every episode, so rounds close in every run.
    _, t1 = up("--preset", "tiny", "--agent-workers", "2", "--episodes", str(E1), "--out",
               str(out), "--run", run, "--set", "target_every=40")
    first = episodes(out)
    assert [r["episode"] for r in first] == list(range(1, E1 + 1))
    c1, s1 = counters(out), snapshot(state, run)
    assert s1["env"]["episode"] == E1 and s1["env"]["global_step"] == first[-1]["global_step"]
    v1 = int(s1["target"]["version"])
    assert v1 >= 1 and v1 == c1["target_averager/target_averager"]["version"]
    size1 = c1["replay/replay"]["size"]
    assert size1 > 0

    # A fresh run into it would silently continue: refused, pointing at --resume.
    again = mapf("up", "--preset", "tiny", "--out", str(out), "--no-eval", timeout=60)
    assert again.returncode == 2 and "--resume" in again.stderr, again.stderr

    # Nothing left to do: it starts, restores, stops at once and saves the same state.
    out2, t2 = up("--resume", str(out), "--episodes", str(E1))
    assert f"at episode {E1}, env step {s1['env']['global_step']}, θ⁻ v{v1}" in out2, out2
    assert len(episodes(out)) == E1, "a resumed run at its total ran episodes"
    c2, s2 = counters(out), snapshot(state, run)
    assert_same(s1["env"], s2["env"], "env")
    assert_same(s1["target"], s2["target"], "target")
    for a in AGENTS:
        assert c2[f"agent_worker/{a}"]["restored_slots"] == 4, a
        if s1[a]["team_state"]["target_version"] < v1:
            # A round closed as it stopped, after this worker's last save: it takes that θ⁻
            # on resuming, as it would have running on; its optimizer state stays.
            assert s2[a]["team_state"]["target_version"] == v1, a
            assert_same(s1[a]["team_state"]["learner"]["optimizer"],
                        s2[a]["team_state"]["learner"]["optimizer"], a)
        else:
            assert_same(s1[a], s2[a], a)  # θ, Adam moments, θ⁻, counts, rng: bit for bit
    assert c2["env_worker/env_worker-0"]["restored_episodes"] == E1
    assert c2["env_worker/env_worker-0"]["env_steps"] == s1["env"]["global_step"]
    assert c2["target_averager/target_averager"]["restored_version"] == v1
    assert c2["replay/replay"]["restored"] == size1

    # The run's total raised: it goes on from episode E1 + 1.
    _, t3 = up("--resume", str(out), "--episodes", str(E2))
    later = episodes(out)[E1:]
    c3 = counters(out)
    assert [r["episode"] for r in later] == list(range(E1 + 1, E2 + 1))
    assert [r["env_episode"] for r in later] == list(range(E1 + 1, E2 + 1))
    cfg = load_settings(out)
    assert later[0]["epsilon"] == pytest.approx(
        linear_epsilon(E1, cfg.eps_start, cfg.eps_end, cfg.eps_decay_episodes))
    g1 = first[-1]["global_step"]
    assert later[0]["global_step"] > g1 and later[0]["env_steps"] > first[-1]["env_steps"]
    assert later[-1]["global_step"] - g1 <= (E2 - E1) * cfg.max_steps  # on from g1, not 0
    assert later[-1]["updates"] > first[-1]["updates"]  # run totals continue
    averager = c3["target_averager/target_averager"]
    assert averager["restored_version"] == v1 and averager["rounds_closed"] >= 1
    assert averager["version"] > v1 and later[-1]["target_version"] >= v1
    replay = c3["replay/replay"]
    assert replay["restored"] == size1 and replay["transitions_inserted"] > 0
    assert replay["size"] > size1 or replay["size"] == cfg.replay_capacity
    for a in AGENTS:
        w = c3[f"agent_worker/{a}"]
        assert w["restored_slots"] == 4 and w["updates"] > c1[f"agent_worker/{a}"]["updates"], a
    s3 = snapshot(state, run)
    assert s3["env"]["episode"] == E2 and s3["target"]["version"] == averager["version"]
    assert_no_children(out, run)
    print(f"resume figures: run 1 {t1:.0f}s to episode {E1}, env step {g1}, θ⁻ v{v1}; "
          f"no-op resume {t2:.0f}s; run 3 {t3:.0f}s to episode {E2}, env step "
          f"{later[-1]['global_step']}, θ⁻ v{averager['version']}; replay {size1} → "
          f"{replay['size']}")
