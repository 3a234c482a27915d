"""World rules of mapf.world.grid: moves, conflicts, commits, rewards and episode ends."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.world import grid
from mapf.world.grid import ACTION_DELTAS, DOWN, LEFT, RIGHT, STAY, UP, GridWorld, WorldConfig

Cells = list[tuple[int, int]]


def world(
    shape: tuple[int, int], agents: Cells, goals: Cells = [], obstacles: Cells = [],  # noqa: B006
    seed: int = 0, **cfg: float | str,
) -> GridWorld:
    """A single-team world with agents at `agents` (in order) and goals at `goals`."""
    g = np.zeros(shape, dtype=bool)
    obs = np.zeros(shape, dtype=bool)
    g[tuple(np.array(goals, dtype=int).reshape(-1, 2).T)] = True
    obs[tuple(np.array(obstacles, dtype=int).reshape(-1, 2).T)] = True
    w = GridWorld(WorldConfig(k=1, **cfg), seed=seed)  # type: ignore[arg-type]
    w.reset(g, n_agents=len(agents), obstacles=obs, positions=np.array(agents).reshape(-1, 2))
    return w


def act(*a: int) -> np.ndarray:
    return np.array(a, dtype=np.int64)


def test_constants_match_contract() -> None:
    assert (grid.N_ACTIONS, STAY, UP, DOWN, LEFT, RIGHT) == (5, 0, 1, 2, 3, 4)
    assert ACTION_DELTAS.tolist() == [[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]]
    assert [grid.n_channels(t) for t in (1, 2, 3)] == [3, 5, 6] and grid.N_FEATURES == 9


def test_single_moves_follow_deltas() -> None:
    w = world((5, 5), [(2, 2)])
    path = [(UP, (1, 2)), (RIGHT, (1, 3)), (DOWN, (2, 3)), (LEFT, (2, 2)), (STAY, (2, 2))]
    for a, expect in path:
        r = w.step(act(a))
        assert tuple(w.positions[0]) == expect
        assert r.collisions == 0


@pytest.mark.parametrize(
    ("start", "a"), [((0, 0), UP), ((0, 0), LEFT), ((3, 4), DOWN), ((3, 4), RIGHT)]
)
def test_border_blocks(start: tuple[int, int], a: int) -> None:
    w = world((4, 5), [start])
    r = w.step(act(a))
    assert tuple(w.positions[0]) == start
    assert r.collisions == 1


R, L, D, U, S = RIGHT, LEFT, DOWN, UP, STAY


@pytest.mark.parametrize(
    ("shape", "agents", "actions", "after", "collisions"),
    [
        # obstacle at (1, 2) blocks agent 1, and agent 0 that follows it
        ((3, 4), [(1, 0), (1, 1)], (R, R), [(1, 0), (1, 1)], 2),
        # swap refused, both stay
        ((1, 4), [(0, 1), (0, 2)], (R, L), [(0, 1), (0, 2)], 2),
        # refused swap blocks the follower behind it
        ((1, 5), [(0, 0), (0, 1), (0, 2)], (R, R, L), [(0, 0), (0, 1), (0, 2)], 3),
        # a chain following into vacated cells moves as one
        ((1, 6), [(0, 0), (0, 1), (0, 2), (0, 3)], (R, R, R, R),
         [(0, 1), (0, 2), (0, 3), (0, 4)], 0),
        # a chain into a staying agent fails all the way back
        ((1, 6), [(0, 0), (0, 1), (0, 2), (0, 3)], (R, R, R, S),
         [(0, 0), (0, 1), (0, 2), (0, 3)], 3),
        # a chain whose head walks into the border fails entirely
        ((1, 4), [(0, 0), (0, 1), (0, 2), (0, 3)], (R, R, R, R),
         [(0, 0), (0, 1), (0, 2), (0, 3)], 4),
        # a clockwise rotation of four agents all move
        ((2, 2), [(0, 0), (0, 1), (1, 1), (1, 0)], (R, D, L, U),
         [(0, 1), (1, 1), (1, 0), (0, 0)], 0),
    ],
)
def test_conflict_cases(
    shape: tuple[int, int], agents: Cells, actions: tuple[int, ...], after: Cells, collisions: int
) -> None:
    w = world(shape, agents, obstacles=[(1, 2)] if shape == (3, 4) else [])
    r = w.step(act(*actions))
    assert w.positions.tolist() == [list(p) for p in after]
    assert r.collisions == collisions


def test_contested_cell_goes_to_exactly_one_and_either_can_win() -> None:
    winners = set()
    for seed in range(40):
        w = world((3, 3), [(1, 0), (1, 2), (0, 1)], seed=seed)
        r = w.step(act(RIGHT, LEFT, DOWN))  # three agents want (1, 1)
        on_centre = [i for i in range(3) if tuple(w.positions[i]) == (1, 1)]
        assert len(on_centre) == 1
        assert r.collisions == 2
        winners.add(on_centre[0])
    assert winners == {0, 1, 2}


def test_contest_is_reproducible_for_a_seed() -> None:
    runs = []
    for _ in range(2):
        w = world((3, 3), [(1, 0), (1, 2)], seed=7)
        w.step(act(RIGHT, LEFT))
        runs.append(w.positions.tolist())
    assert runs[0] == runs[1]


def test_chain_behind_contest_loser_stays() -> None:
    # 0 -> (1,1) and 1 -> (1,1) contest; 2 follows 1. If 1 loses, 2 must stay as well.
    outcomes = set()
    for seed in range(30):
        w = world((3, 4), [(1, 0), (1, 2), (1, 3), (0, 1)], seed=seed)
        w.step(act(RIGHT, LEFT, LEFT, STAY))
        p = w.positions.tolist()
        outcomes.add(p[1] == [1, 1])
        if p[1] == [1, 1]:
            assert p[0] == [1, 0] and p[2] == [1, 2]
        else:
            assert p[0] == [1, 1] and p[1] == [1, 2] and p[2] == [1, 3]
    assert outcomes == {True, False}


def test_no_two_agents_share_a_cell_random_property() -> None:
    for seed in range(6):
        rng = np.random.default_rng(seed)
        h, wd = int(rng.integers(4, 12)), int(rng.integers(4, 12))
        obstacles = rng.random((h, wd)) < 0.15
        goals = (rng.random((h, wd)) < 0.2) & ~obstacles
        n = int(min((~obstacles).sum(), rng.integers(5, h * wd // 2)))
        w = GridWorld(WorldConfig(k=2, max_steps=10_000), seed=seed)
        w.reset(goals, n_agents=n, obstacles=obstacles)
        for _ in range(150):
            before = w.positions.copy()
            was = w.committed.copy()
            a = rng.integers(0, grid.N_ACTIONS, size=n)
            r = w.step(a)
            pos = w.positions
            flat = pos[:, 0] * wd + pos[:, 1]
            assert np.unique(flat).size == n
            assert not obstacles[pos[:, 0], pos[:, 1]].any()
            assert ((pos >= 0) & (pos < [h, wd])).all()
            moved = (pos != before).any(axis=1)
            # a mover went exactly where its action points; committed agents never move
            assert (pos[moved] == before[moved] + ACTION_DELTAS[a[moved]]).all()
            assert not moved[was].any()
            # no two agents swapped cells
            src = {tuple(b): i for i, b in enumerate(before)}
            for i in np.flatnonzero(moved):
                j = src.get(tuple(pos[i]))
                if j is not None:
                    assert tuple(pos[j]) != tuple(before[i])
            wanted = (a != STAY) & ~was
            assert r.collisions == int((wanted & ~moved).sum())


def test_commit_on_own_goal_reward_and_permanence() -> None:
    w = world((3, 3), [(0, 0), (2, 2)], goals=[(0, 1), (1, 1)], commit_reward=7.0, step_penalty=0.5,
              commit_on="enter")
    r = w.step(act(RIGHT, STAY))
    assert r.rewards.dtype == np.float32
    assert r.rewards.tolist() == [7.0, -0.5]
    assert r.newly_committed.tolist() == [True, False]
    assert r.committed.tolist() == [True, False]
    assert w.covered[0, 1] and not w.covered[1, 1]
    assert w.completion() == 0.5
    # the committed agent ignores its actions from now on and earns 0
    for a in (DOWN, LEFT, RIGHT):
        r = w.step(act(a, STAY))
        assert tuple(w.positions[0]) == (0, 1)
        assert r.rewards.tolist() == [0.0, -0.5]
        assert r.newly_committed.tolist() == [False, False]
        assert r.committed.tolist() == [True, False]
        assert r.collisions == 0  # ignored actions are not blocked moves


def test_agent_starting_on_goal_commits_when_it_stays() -> None:
    w = world((3, 3), [(1, 1), (0, 0)], goals=[(1, 1), (2, 2)])
    assert not w.committed.any()
    r = w.step(act(STAY, STAY))
    assert r.newly_committed.tolist() == [True, False]


def test_passing_over_a_goal_commits_and_stops() -> None:
    w = world((1, 4), [(0, 0)], goals=[(0, 1), (0, 3)], commit_on="enter")
    w.step(act(RIGHT))
    w.step(act(RIGHT))
    assert tuple(w.positions[0]) == (0, 1)
    assert w.committed[0]


def test_agents_cannot_enter_a_committed_agents_cell() -> None:
    w = world((1, 3), [(0, 1), (0, 0)], goals=[(0, 1), (0, 2)])
    w.step(act(STAY, STAY))
    r = w.step(act(STAY, RIGHT))
    assert w.positions.tolist() == [[0, 1], [0, 0]]
    assert r.collisions == 1


def test_other_teams_goal_does_not_commit() -> None:
    goals = np.full((1, 4), -1)
    goals[0, 1] = 1  # team 1's goal
    goals[0, 3] = 0
    w = GridWorld(WorldConfig(k=1, n_teams=2, commit_on="enter"), seed=0)
    w.reset(goals, n_agents=[1, 1], positions=np.array([[0, 0], [0, 2]]))
    assert w.teams.tolist() == [0, 1]
    r = w.step(act(RIGHT, STAY))  # team 0 agent steps on team 1's goal
    assert not r.newly_committed.any()
    assert r.rewards.tolist() == pytest.approx([-0.05, -0.05])
    r = w.step(act(RIGHT, LEFT))  # 0 wants (0,2) while 1 wants (0,1): a swap, both stay
    assert w.positions.tolist() == [[0, 1], [0, 2]]
    w.step(act(LEFT, LEFT))  # 0 steps off, 1 steps on its own goal
    assert w.committed.tolist() == [False, True]
    assert w.team_completion().tolist() == [0.0, 1.0]
    assert w.completion() == 0.5


def test_done_when_all_goals_covered_not_truncated() -> None:
    w = world((1, 5), [(0, 0), (0, 4), (0, 2)], goals=[(0, 1)], max_steps=5, commit_on="enter")
    r = w.step(act(RIGHT, STAY, STAY))
    assert r.done and not r.truncated
    assert w.completion() == 1.0


def test_done_when_all_agents_committed_with_goals_left() -> None:
    w = world((1, 5), [(0, 0)], goals=[(0, 1), (0, 3)], max_steps=5, commit_on="enter")
    r = w.step(act(RIGHT))
    assert r.done and not r.truncated
    assert w.completion() == 0.5


def test_truncated_exactly_at_max_steps() -> None:
    w = world((1, 5), [(0, 0)], goals=[(0, 4)], max_steps=3)
    for t in (1, 2):
        r = w.step(act(STAY))
        assert not r.done and w.t == t
    r = w.step(act(STAY))
    assert r.done and r.truncated and w.t == 3


def test_commit_on_last_step_is_not_truncated() -> None:
    w = world((1, 3), [(0, 0)], goals=[(0, 1)], max_steps=1, commit_on="enter")
    r = w.step(act(RIGHT))
    assert r.done and not r.truncated


def test_default_agent_count_per_team_and_random_placement() -> None:
    goals = np.full((6, 6), -1)
    goals[0, :3] = 0
    goals[5, :2] = 1
    w = GridWorld(WorldConfig(n_teams=2), seed=3)
    w.reset(goals)
    assert w.n_agents == 5 and w.teams.tolist() == [0, 0, 0, 1, 1]
    assert np.unique(w.positions[:, 0] * 6 + w.positions[:, 1]).size == 5
    w.reset(goals, n_agents=4)  # an int is every team's count
    assert w.teams.tolist() == [0] * 4 + [1] * 4
    assert w.height == 6 and w.width == 6 and w.t == 0
    w.reset(np.zeros((3, 9), dtype=bool), n_agents=[2, 0])  # sizes change between episodes
    assert (w.height, w.width, w.n_agents) == (3, 9, 2)


def test_same_seed_same_episode() -> None:
    traj = []
    for _ in range(2):
        rng = np.random.default_rng(1)
        w = GridWorld(WorldConfig(k=2), seed=11)
        w.reset(rng.random((10, 10)) < 0.3)
        for _ in range(20):
            w.step(rng.integers(0, 5, size=w.n_agents))
        traj.append(w.positions.copy())
    assert (traj[0] == traj[1]).all()


def test_state_views_are_read_only() -> None:
    w = world((3, 3), [(0, 0)], goals=[(1, 1)])
    for arr in (w.positions, w.teams, w.committed, w.goal_team, w.covered, w.obstacles):
        with pytest.raises(ValueError):
            arr[(0,) * arr.ndim] = 1


@pytest.mark.parametrize(
    "kwargs",
    [
        {"goals": np.zeros(4, dtype=bool)},
        {"goals": np.full((3, 3), 5)},
        {"goals": np.zeros((3, 3), dtype=bool), "n_agents": 10},
        {"goals": np.ones((2, 2), dtype=bool), "obstacles": np.eye(2, dtype=bool)},
        {"goals": np.zeros((2, 2), dtype=bool), "n_agents": 2, "positions": np.array([[0, 0]] * 2)},
        {"goals": np.zeros((2, 2), dtype=bool), "n_agents": 1, "positions": np.array([[2, 0]])},
    ],
)
def test_reset_rejects_bad_layouts(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        GridWorld(WorldConfig()).reset(**kwargs)


def test_step_rejects_bad_actions_and_needs_reset() -> None:
    with pytest.raises(RuntimeError):
        GridWorld(WorldConfig()).step(act(0))
    w = world((3, 3), [(0, 0), (1, 1)])
    for bad in (act(0), act(0, 5), act(-1, 0), np.array([0.0, 1.0])):
        with pytest.raises(ValueError):
            w.step(bad)
