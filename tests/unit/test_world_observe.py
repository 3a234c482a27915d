"""Observations of mapf.world.grid: each channel, both frames and every feature."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.world.grid import (
    DOWN,
    LEFT,
    N_FEATURES,
    RIGHT,
    STAY,
    UP,
    CommitRule,
    GridWorld,
    Observation,
    WorldConfig,
)

WALL, OWN, GOAL = 0, 1, 2


def world(
    goals: np.ndarray,
    agents: list[tuple[int, int]],
    n_agents: int | list[int] | None = None,
    obstacles: np.ndarray | None = None,
    k: int = 1,
    n_teams: int = 1,
    commit_on: CommitRule = "stay",
) -> tuple[GridWorld, Observation]:
    w = GridWorld(WorldConfig(k=k, n_teams=n_teams, max_steps=1000, commit_on=commit_on), seed=0)
    n = len(agents) if n_agents is None else n_agents
    obs = w.reset(goals, n_agents=n, obstacles=obstacles, positions=np.array(agents))
    return w, obs


def cur(obs: Observation, i: int, ch: int) -> list[list[int]]:
    return obs.spatial[i, 1, ch].astype(int).tolist()


def reference_frames(w: GridWorld) -> np.ndarray:
    """Per-agent Python loop over the view, straight from the public state (the spec)."""
    k, t_all = w.config.k, w.config.n_teams
    v = 2 * k + 1
    c = 3 if t_all == 1 else 3 + t_all
    out = np.zeros((w.n_agents, c, v, v), dtype=bool)
    occupant = {tuple(p): w.teams[i] for i, p in enumerate(w.positions)}
    for i, (r0, c0) in enumerate(w.positions):
        me = w.teams[i]
        for dr in range(-k, k + 1):
            for dc in range(-k, k + 1):
                r, col = r0 + dr, c0 + dc
                y, x = dr + k, dc + k
                if not (0 <= r < w.height and 0 <= col < w.width) or w.obstacles[r, col]:
                    out[i, WALL, y, x] = True
                    continue
                if (r, col) in occupant:
                    u = occupant[(r, col)]
                    out[i, OWN if u == me else 2 + (u - me) % t_all, y, x] = True
                g = w.goal_team[r, col]
                if g >= 0 and not w.covered[r, col]:
                    out[i, GOAL if g == me else c - 1, y, x] = True
    return out


def test_shapes_dtypes_and_obs_dim() -> None:
    w, obs = world(np.zeros((6, 7), dtype=bool), [(0, 0), (3, 3)], k=2, n_teams=1)
    assert obs.spatial.shape == (2, 2, 3, 5, 5) and obs.spatial.dtype == np.bool_
    assert obs.features.shape == (2, N_FEATURES) and obs.features.dtype == np.float32
    assert w.obs_dim == 2 * 3 * 25 + 9
    w3 = GridWorld(WorldConfig(k=3, n_teams=3))
    assert w3.obs_dim == 2 * 6 * 49 + 9


def test_walls_at_the_border_and_obstacles() -> None:
    obstacles = np.zeros((4, 5), dtype=bool)
    obstacles[1, 1] = True
    w, obs = world(np.zeros((4, 5), dtype=bool), [(0, 0), (3, 4), (2, 2)], obstacles=obstacles)
    assert cur(obs, 0, WALL) == [[1, 1, 1], [1, 0, 0], [1, 0, 1]]
    assert cur(obs, 1, WALL) == [[0, 0, 1], [0, 0, 1], [1, 1, 1]]
    assert cur(obs, 2, WALL) == [[1, 0, 0], [0, 0, 0], [0, 0, 0]]


def test_wide_view_on_tiny_grid_is_mostly_wall() -> None:
    w, obs = world(np.zeros((1, 1), dtype=bool), [(0, 0)], k=2)
    expect = np.ones((5, 5), dtype=int)
    expect[2, 2] = 0
    assert cur(obs, 0, WALL) == expect.tolist()
    assert cur(obs, 0, OWN)[2] == [0, 0, 1, 0, 0]


def test_own_agents_channel_includes_self_and_committed() -> None:
    goals = np.zeros((3, 3), dtype=bool)
    goals[0, 0] = True
    w, obs = world(goals, [(1, 1), (0, 0), (2, 1)])
    assert cur(obs, 0, OWN) == [[1, 0, 0], [0, 1, 0], [0, 1, 0]]
    obs = w.step(np.array([STAY, STAY, STAY])).obs  # agent 1 commits on (0, 0)
    assert w.committed.tolist() == [False, True, False]
    assert cur(obs, 0, OWN) == [[1, 0, 0], [0, 1, 0], [0, 1, 0]]
    assert cur(obs, 1, OWN) == [[0, 0, 0], [0, 1, 0], [0, 0, 1]]


def test_goal_channel_shows_uncovered_goals_only() -> None:
    goals = np.zeros((4, 4), dtype=bool)
    goals[0, 1] = goals[2, 2] = goals[3, 3] = True
    w, obs = world(goals, [(1, 1), (0, 0)], commit_on="enter")
    assert cur(obs, 0, GOAL) == [[0, 1, 0], [0, 0, 0], [0, 0, 1]]
    assert cur(obs, 1, GOAL) == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]
    obs = w.step(np.array([STAY, RIGHT])).obs  # agent 1 covers (0, 1)
    assert w.covered[0, 1]
    assert cur(obs, 0, GOAL) == [[0, 0, 0], [0, 0, 0], [0, 0, 1]]
    assert cur(obs, 0, OWN) == [[0, 1, 0], [0, 1, 0], [0, 0, 0]]
    assert obs.spatial[0, 0, GOAL, 0, 1]  # frame t-1 still shows it


def test_multi_team_channels_in_relative_order() -> None:
    goals = np.full((3, 5), -1)
    goals[0, 1], goals[0, 2], goals[0, 3] = 0, 1, 2
    # team 0 at (1,1), team 1 at (1,2), team 2 at (1,3)
    w, obs = world(goals, [(1, 1), (1, 2), (1, 3)], n_agents=[1, 1, 1], n_teams=3)
    assert obs.spatial.shape[2] == 6
    # agent 0 (team 0): ch3 = team 1, ch4 = team 2, ch5 = goals of teams 1 and 2
    assert cur(obs, 0, 3) == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]
    assert cur(obs, 0, 4) == [[0, 0, 0]] * 3  # team 2 is out of view
    assert cur(obs, 0, GOAL) == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert cur(obs, 0, 5) == [[0, 0, 1], [0, 0, 0], [0, 0, 0]]
    # agent 1 (team 1): ch3 = team 2 (right), ch4 = team 0 (left)
    assert cur(obs, 1, OWN) == [[0, 0, 0], [0, 1, 0], [0, 0, 0]]
    assert cur(obs, 1, 3) == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]
    assert cur(obs, 1, 4) == [[0, 0, 0], [1, 0, 0], [0, 0, 0]]
    assert cur(obs, 1, GOAL) == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert cur(obs, 1, 5) == [[1, 0, 1], [0, 0, 0], [0, 0, 0]]
    # agent 2 (team 2): ch3 = team 0 (out of view), ch4 = team 1 (left)
    assert cur(obs, 2, 3) == [[0, 0, 0]] * 3
    assert cur(obs, 2, 4) == [[0, 0, 0], [1, 0, 0], [0, 0, 0]]
    assert cur(obs, 2, 5) == [[1, 0, 0], [0, 0, 0], [0, 0, 0]]


def test_two_teams_have_no_duplicate_channel() -> None:
    goals = np.full((1, 3), -1)
    goals[0, 2] = 1
    w, obs = world(goals, [(0, 0), (0, 1)], n_agents=[1, 1], n_teams=2)
    assert obs.spatial.shape[2] == 5
    assert cur(obs, 0, 3) == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]
    assert cur(obs, 0, 4) == [[0, 0, 0]] * 3
    assert cur(obs, 1, 3) == [[0, 0, 0], [1, 0, 0], [0, 0, 0]]
    assert cur(obs, 1, 4) == [[0, 0, 0]] * 3 and cur(obs, 1, GOAL)[1] == [0, 0, 1]


def test_frames_t_minus_one_and_t() -> None:
    w, obs = world(np.zeros((1, 4), dtype=bool), [(0, 1), (0, 3)])
    assert (obs.spatial[:, 0] == obs.spatial[:, 1]).all()  # at reset both frames equal
    before = obs.spatial[:, 1].copy()
    obs = w.step(np.array([RIGHT, STAY])).obs
    assert (obs.spatial[:, 0] == before).all()
    assert cur(obs, 0, OWN) == [[0, 0, 0], [0, 1, 1], [0, 0, 0]]
    assert obs.spatial[0, 0, OWN].astype(int).tolist() == [[0, 0, 0], [0, 1, 0], [0, 0, 0]]
    assert cur(obs, 0, WALL) == [[1, 1, 1], [0, 0, 0], [1, 1, 1]]
    assert obs.spatial[0, 0, WALL, 1].astype(int).tolist() == [0, 0, 0]
    again = w.observe()
    assert (again.spatial == obs.spatial).all() and (again.features == obs.features).all()
    obs2 = w.step(np.array([STAY, STAY])).obs
    assert (obs2.spatial[:, 0] == obs.spatial[:, 1]).all()


def test_returned_observations_are_read_only_and_stay_as_they_were() -> None:
    w, obs = world(np.zeros((3, 3), dtype=bool), [(1, 1)])
    keep = obs.spatial.copy()
    with pytest.raises(ValueError, match="read-only"):
        obs.spatial[:] = False  # the world builds frame t+1 from this array: no writes
    with pytest.raises(ValueError, match="read-only"):
        obs.features[:] = 5
    nxt = w.step(np.array([RIGHT])).obs
    assert (nxt.spatial[:, 0] == keep[:, 1]).all()
    assert (obs.spatial == keep).all()  # an observation handed out never changes
    assert w.observe() is nxt


@pytest.mark.parametrize("k", [0, 1, 5, 6, 7, 8, 12])
def test_frames_match_a_cell_by_cell_cut_for_every_view_width(k: int) -> None:
    # Views up to 15 cells wide are stored as overlapping 16-byte rows, wider ones byte-exact:
    # both must give exactly the window, whatever the neighbouring agents' frames hold.
    rng = np.random.default_rng(k)
    goals = rng.random((30, 37)) < 0.1
    w = GridWorld(WorldConfig(k=k, max_steps=100), seed=k)
    obs = w.reset(goals, n_agents=int(goals.sum()) + 9)
    for _ in range(25):
        prev = obs.spatial[:, 1].copy()
        obs = w.step(rng.integers(0, 5, w.n_agents)).obs
        assert (obs.spatial[:, 1] == reference_frames(w)).all()
        assert (obs.spatial[:, 0] == prev).all()


def test_features_one_hot_reward_position_goals() -> None:
    goals = np.zeros((5, 9), dtype=bool)
    goals[0, 0] = goals[0, 1] = goals[4, 8] = True
    w, obs = world(goals, [(0, 2), (4, 0), (1, 1)], k=1, commit_on="enter")
    f = obs.features
    assert f[:, :5].tolist() == [[1, 0, 0, 0, 0]] * 3  # STAY at reset
    assert f[:, 5].tolist() == [0, 0, 0]
    assert f[:, 6].tolist() == pytest.approx([0.0, 1.0, 0.25])
    assert f[:, 7].tolist() == pytest.approx([2 / 8, 0.0, 1 / 8])
    assert f[:, 8].tolist() == pytest.approx([1 / 9, 0.0, 2 / 9])
    # agent 0 walks onto (0, 1) and commits; agent 1 bumps into the wall; agent 2 goes down
    f = w.step(np.array([LEFT, DOWN, DOWN])).obs.features
    assert f[:, :5].tolist() == [[0, 0, 0, 1, 0], [0, 0, 1, 0, 0], [0, 0, 1, 0, 0]]
    assert f[:, 5].tolist() == pytest.approx([10.0, -0.05, -0.05])
    assert f[:, 6].tolist() == pytest.approx([0.0, 1.0, 0.5])
    assert f[:, 7].tolist() == pytest.approx([1 / 8, 0.0, 1 / 8])
    assert f[:, 8].tolist() == pytest.approx([1 / 9, 0.0, 0.0])  # (0,1) is covered now
    # a committed agent's ignored action shows as STAY, its reward as 0
    f = w.step(np.array([RIGHT, UP, UP])).obs.features
    assert f[0, :5].tolist() == [1, 0, 0, 0, 0] and f[0, 5] == 0.0
    assert f[1, :5].tolist() == [0, 1, 0, 0, 0]


def test_position_features_on_single_row_and_column() -> None:
    w, obs = world(np.zeros((1, 1), dtype=bool), [(0, 0)])
    assert obs.features[0, 6:8].tolist() == [0.0, 0.0]


def test_goals_in_view_counts_own_team_only() -> None:
    goals = np.full((3, 3), -1)
    goals[0, 0], goals[0, 1], goals[2, 2] = 0, 1, 1
    w, obs = world(goals, [(1, 1), (1, 0)], n_agents=[1, 1], n_teams=2)
    assert obs.features[:, 8].tolist() == pytest.approx([1 / 9, 1 / 9])


@pytest.mark.parametrize(("n_teams", "k"), [(1, 2), (2, 1), (3, 3), (6, 1), (1, 0)])
def test_matches_reference_over_random_episodes(n_teams: int, k: int) -> None:
    rng = np.random.default_rng(n_teams * 10 + k)
    h, wd = 9, 12
    obstacles = rng.random((h, wd)) < 0.1
    goals = np.where(rng.random((h, wd)) < 0.3, rng.integers(0, n_teams, (h, wd)), -1)
    goals[obstacles] = -1
    w = GridWorld(WorldConfig(k=k, n_teams=n_teams, max_steps=1000), seed=5)
    obs = w.reset(goals, obstacles=obstacles)
    prev = reference_frames(w)
    v2 = (2 * k + 1) ** 2
    for _ in range(40):
        expect = reference_frames(w)
        assert (obs.spatial[:, 1] == expect).all()
        assert (obs.spatial[:, 0] == prev).all()
        assert obs.features[:, 8] * v2 == pytest.approx(expect[:, GOAL].sum(axis=(1, 2)))
        prev = expect
        obs = w.step(rng.integers(0, 5, size=w.n_agents)).obs
    assert w.committed.any()  # covering happened, so hidden goals were exercised
