"""Several teams in one run (issue 18): split patterns, per-team replay and θ⁻, evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mapf.commands.eval_cmd import eval_teams
from mapf.commands.evaluation import PatternSpec, evaluate
from mapf.learn.acting import PendingTransitions
from mapf.learn.evaluate import policy_of
from mapf.learn.presets import TrainConfig, get_preset
from mapf.learn.runner import LocalRunner, team_slots
from mapf.learn.team import SlotTeam
from mapf.learn.world_setup import spatial_shape, view_fields
from mapf.world.teams import split_among_teams, team_counts


def two_teams(**kw: object) -> TrainConfig:
    base = dict(episodes=4, min_replay=40, target_every=25, slots=3, hidden=(16,), batch_size=4,
                teams=2)
    return TrainConfig.model_validate({**get_preset("tiny").model_dump(), **base, **kw})


def test_a_pattern_splits_into_contiguous_parts_of_equal_size() -> None:
    g = np.zeros((9, 9), dtype=bool)
    g[2:7, 1:8] = True  # 35 goals
    split = split_among_teams(g, 3, 0.0)  # along the columns
    assert np.bincount(split[g]).tolist() == [12, 12, 11]
    for team in range(3):  # each team's goals form one run of columns
        cols = np.unique(np.nonzero(split == team)[1])
        assert cols.max() - cols.min() <= 3
    assert (split[~g] == -1).all() and (split_among_teams(g, 1, 2.0)[g] == 0).all()
    assert team_counts(split, 3, None) == (12, 12, 11)
    assert team_counts(split, 3, 70) == (24, 24, 22) and sum(team_counts(split, 3, 36)) == 36


def test_each_team_learns_from_its_own_bodies_only() -> None:
    cfg = two_teams()
    runner = LocalRunner(cfg)
    assert spatial_shape(cfg)[1] == 5  # walls, own agents, own goals, the other team, its goals
    seen: list[set[int]] = [set(), set()]

    class Watched(PendingTransitions):
        def __init__(self, team: int) -> None:
            super().__init__()
            self.team = team

        def hold(self, bodies: np.ndarray, *rest: np.ndarray) -> None:
            assert (runner.world.teams[bodies] == self.team).all()  # never another team's body
            seen[self.team].update(int(b) for b in bodies)
            super().hold(bodies, *rest)

    for t, unit in enumerate(runner.units):
        unit.pending = Watched(t)
    for _ in range(3):
        metrics = runner.run_episode()
    assert all(seen) and len(metrics["team_completion"]) == 2
    assert all(u.replay.size > 0 for u in runner.units)
    # Each team's θ⁻ is the mean of its own slots: they trained apart and differ.
    teams = [u.team for u in runner.units]
    for team in teams:
        team.average_target(team.target_version + 1)
        assert isinstance(team, SlotTeam)
        torch.testing.assert_close(team.target_flat(), team.ensemble.mean_flat().detach().cpu())
    assert not torch.equal(teams[0].target_flat(), teams[1].target_flat())


def test_slots_go_round_robin_within_each_team() -> None:
    assert team_slots(np.array([0, 0, 0, 1, 1, 0]), 2).tolist() == [0, 1, 0, 0, 1, 1]


def test_evaluation_drives_each_team_with_its_own_network(tmp_path: Path) -> None:
    cfg = two_teams()
    runner = LocalRunner(cfg)
    runner.run_episode()
    policy = policy_of(runner.networks(), runner.spec)
    summary, results = evaluate(policy, PatternSpec(shape="x"), size=16, k=cfg.k, steps=10,
                                episodes=1, seed=0, goals_range=(1, 1), view=view_fields(cfg),
                                teams=2)
    assert summary["teams"] == 2 and len(summary["team_completion"]) == 2
    assert results[0].n_agents == results[0].n_goals  # one body a goal, split with the goals
    with pytest.raises(ValueError, match="trained with 2 team"):
        eval_teams(3, cfg, own_nets=True)
    assert eval_teams(3, cfg, own_nets=False) == 3 and eval_teams(None, cfg, True) == 2
