"""The env worker's side of several teams: bodies to their own team's workers only, and the
episode result's per-team scalars folded into `train --local`'s lists."""

from __future__ import annotations

import numpy as np
import pytest


def test_each_teams_bodies_go_only_to_that_teams_workers() -> None:
    from services.env_worker.workers import assign_team_bodies

    body_team = np.array([0, 1, 1, 0, 2, 1, 0, 2, 1])
    by_team = [{"a0": 2}, {"b0": 1, "b1": 3}, {"c0": 4}]
    names, owner, slots = assign_team_bodies(body_team, by_team, offsets=[1, 0, 2])
    assert sorted(names) == ["a0", "b0", "b1", "c0"] and len(set(names)) == len(names)
    for t, workers in enumerate(by_team):
        mine = body_team == t
        assert {names[o] for o in owner[mine]} <= set(workers)  # never another team's worker
        for body in np.flatnonzero(mine):
            assert 0 <= slots[body] < workers[names[owner[body]]]  # a slot the worker has
    # Team 1's four bodies round-robin over its four slots: every slot drives one.
    team1 = np.flatnonzero(body_team == 1)
    assert sorted(zip(owner[team1], slots[team1], strict=True)) == sorted(
        {(names.index(w), s) for w, n in by_team[1].items() for s in range(n)})


def test_one_team_assigns_as_before() -> None:
    from services.env_worker.workers import assign_bodies, assign_team_bodies

    workers = {"w1": 3, "w2": 2}
    one = assign_team_bodies(np.zeros(7, dtype=np.int64), [workers], offsets=[3])
    names, owner, slots = assign_bodies(7, workers, 3)
    assert one[0] == names and np.array_equal(one[1], owner) and np.array_equal(one[2], slots)


def test_a_team_without_workers_is_an_error() -> None:
    from services.env_worker.workers import assign_team_bodies

    with pytest.raises(ValueError, match="no live slots"):
        assign_team_bodies(np.array([0, 1]), [{"a": 1}, {}], offsets=[0, 0])


def test_team_scalars_fold_into_lists() -> None:
    from mapf.commands.monitor import fold_team_results

    result = {"completion": 0.5, "team0_completion": 0.25, "team1_completion": 0.75,
              "team0_reward_per_agent": -1.0, "team1_reward_per_agent": 2.0}
    folded = fold_team_results(result, 2)
    assert folded["team_completion"] == [0.25, 0.75]
    assert folded["team_reward_per_agent"] == [-1.0, 2.0]
    assert not any(k.startswith("team0") or k.startswith("team1") for k in folded)
    assert fold_team_results({"completion": 1.0}, 1) == {"completion": 1.0}
