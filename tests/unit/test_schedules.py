"""ε and learning-rate schedules, and the team applying the lr schedule to its optimizer."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.learn.presets import get_preset
from mapf.learn.runner import LocalRunner
from mapf.learn.schedule import linear_epsilon, linear_lr
from mapf.learn.team import SlotTeam


def test_linear_lr_hand_values() -> None:
    assert linear_lr(0, 5e-4, 1e-4, 100) == pytest.approx(5e-4)
    assert linear_lr(50, 5e-4, 1e-4, 100) == pytest.approx(3e-4)
    assert linear_lr(100, 5e-4, 1e-4, 100) == pytest.approx(1e-4)
    assert linear_lr(10_000, 5e-4, 1e-4, 100) == pytest.approx(1e-4)
    assert linear_lr(50, 5e-4, None, 100) == 5e-4


def test_linear_epsilon_hand_values() -> None:
    assert linear_epsilon(0, 0.5, 0.01, 100) == pytest.approx(0.5)
    assert linear_epsilon(50, 0.5, 0.01, 100) == pytest.approx(0.255)
    assert linear_epsilon(500, 0.5, 0.01, 100) == pytest.approx(0.01)


def test_team_follows_the_lr_schedule() -> None:
    cfg = get_preset("tiny").model_copy(
        update=dict(slots=2, hidden=(8,), batch_size=4, min_replay=8, lr=1e-3, lr_end=5e-4,
                    lr_decay_updates=10)
    )
    runner = LocalRunner(cfg)
    runner.run_episode()
    assert runner.updates > 10
    batch = runner.replay.sample(runner.team.batch_transitions)
    stats = runner.team.train(batch)
    assert stats["lr"] == pytest.approx(5e-4)
    assert isinstance(runner.team, SlotTeam)
    assert all(np.isclose(g["lr"], 5e-4) for g in runner.team.learner.optimizer.param_groups)
