"""The in-process runner: transitions reach the replay, θ⁻ refreshes every τ, resume is exact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mapf.learn.presets import TrainConfig, get_preset
from mapf.learn.replay import ReplayTable
from mapf.learn.runner import LocalRunner
from mapf.learn.team import SlotTeam


def _cfg(**kw: object) -> TrainConfig:
    base = dict(episodes=6, min_replay=50, target_every=30, slots=3, hidden=(16,), batch_size=8)
    return get_preset("tiny").model_copy(update={**base, **kw})


def test_every_acting_body_step_becomes_one_transition() -> None:
    runner = LocalRunner(_cfg())
    m = runner.run_episode()
    assert isinstance(runner.replay, ReplayTable)
    # Each step, every body not yet committed acted once; commits only shrink that count.
    assert 0 < runner.replay.inserts <= m["agents"] * m["steps"]
    assert runner.replay.inserts >= m["steps"]
    assert m["env_steps"] == m["steps"] == runner.env_steps


def test_target_is_mean_of_slots_after_each_round() -> None:
    runner = LocalRunner(_cfg(target_every=10))
    while runner.env_steps < 25:
        runner.run_episode()
    assert runner.team.target_version == runner.env_steps // 10
    # Right after a refresh θ⁻ equals the slot mean; the slots have moved since the start.
    runner.team.average_target(runner.team.target_version + 1)
    assert isinstance(runner.team, SlotTeam)
    assert torch.equal(runner.target_flat(), runner.team.ensemble.mean_flat().detach().cpu())
    assert runner.updates > 0


def test_resume_from_checkpoint_continues_identically(tmp_path: Path) -> None:
    straight = LocalRunner(_cfg())
    for _ in range(3):
        straight.run_episode()
    straight.save_checkpoint(tmp_path / "ck")
    expected = [straight.run_episode() for _ in range(2)]

    resumed = LocalRunner(_cfg())
    resumed.load_checkpoint(tmp_path / "ck")
    assert resumed.episode == 3
    got = [resumed.run_episode() for _ in range(2)]
    for a, b in zip(expected, got, strict=True):
        assert a["completion"] == b["completion"] and a["env_steps"] == b["env_steps"]
        assert np.isclose(a["loss"], b["loss"]) and a["reward_per_agent"] == b["reward_per_agent"]
    assert isinstance(straight.team, SlotTeam) and isinstance(resumed.team, SlotTeam)
    assert torch.equal(straight.team.ensemble.sum_flat(), resumed.team.ensemble.sum_flat())
    assert (tmp_path / "ck" / "DONE").is_file()


def test_missing_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    runner = LocalRunner(_cfg())
    try:
        runner.load_checkpoint(tmp_path / "nothing")
    except FileNotFoundError as err:
        assert "nothing" in str(err)
    else:
        raise AssertionError("expected FileNotFoundError")
