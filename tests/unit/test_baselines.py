"""Reference policies: greedy reads only its view, oracle covers everything, random is uniform."""

from __future__ import annotations

import numpy as np

from mapf.world.baselines import GreedyPolicy, OraclePolicy, RandomPolicy, make_baseline
from mapf.world.grid import DOWN, LEFT, RIGHT, UP, GridWorld, WorldConfig


def _world(goals: np.ndarray, positions: list[tuple[int, int]], k: int = 2) -> GridWorld:
    world = GridWorld(WorldConfig(k=k, max_steps=100), seed=0)
    world.reset(goals, n_agents=len(positions), positions=np.array(positions))
    return world


def test_greedy_heads_for_nearest_visible_goal() -> None:
    goals = np.zeros((9, 9), dtype=bool)
    goals[4, 6] = True  # two cells right of the agent at (4, 4)
    goals[1, 4] = True  # three cells up: farther
    world = _world(goals, [(4, 4)])
    policy = GreedyPolicy(seed=0)
    policy.reset(world)
    assert policy.act(world, world.observe()).tolist() == [RIGHT]


def test_greedy_ignores_goals_outside_view_and_keeps_heading() -> None:
    goals = np.zeros((15, 15), dtype=bool)
    goals[0, 0] = True  # far outside a k=1 view of the agent at (7, 7)
    world = _world(goals, [(7, 7)], k=1)
    policy = GreedyPolicy(seed=3, turn_prob=0.0)
    policy.reset(world)
    first = policy.act(world, world.observe())[0]
    assert first in (UP, DOWN, LEFT, RIGHT)
    # In open space with no goal in view the heading persists.
    for _ in range(3):
        world.step(np.array([first]))
        assert policy.act(world, world.observe())[0] == first


def test_greedy_turns_at_walls() -> None:
    goals = np.zeros((5, 5), dtype=bool)
    goals[4, 4] = True
    world = _world(goals, [(0, 0)], k=1)
    policy = GreedyPolicy(seed=0, turn_prob=0.0)
    policy.reset(world)
    policy.heading[:] = UP  # straight into the top wall
    for _ in range(20):
        a = policy.act(world, world.observe())
        assert a[0] != UP or world.positions[0, 0] > 0


def test_oracle_completes_sparse_pattern() -> None:
    rng = np.random.default_rng(1)
    goals = rng.random((20, 20)) < 0.05
    world = GridWorld(WorldConfig(k=2, max_steps=200), seed=1)
    obs = world.reset(goals)
    policy = OraclePolicy(seed=0)
    policy.reset(world)
    for _ in range(200):
        result = world.step(policy.act(world, obs))
        obs = result.obs
        if result.done:
            break
    assert world.completion() == 1.0


def test_random_policy_uses_every_action() -> None:
    goals = np.zeros((6, 6), dtype=bool)
    goals[0, :] = True
    world = GridWorld(WorldConfig(k=1), seed=0)
    obs = world.reset(goals)
    policy = RandomPolicy(seed=0)
    seen = np.concatenate([policy.act(world, obs) for _ in range(50)])
    assert set(seen.tolist()) == {0, 1, 2, 3, 4}


def test_unknown_baseline_is_a_clear_error() -> None:
    try:
        make_baseline("teleport")
    except ValueError as err:
        assert "teleport" in str(err) and "greedy" in str(err)
    else:
        raise AssertionError("expected ValueError")


def test_greedy_commits_by_staying_on_the_goal_it_reached() -> None:
    goals = np.zeros((7, 7), dtype=bool)
    goals[3, 5] = True
    world = _world(goals, [(3, 3)])  # commit_on="stay", the default
    policy = GreedyPolicy(seed=0)
    policy.reset(world)
    obs = world.observe()
    for _ in range(4):
        result = world.step(policy.act(world, obs))
        obs = result.obs
    assert world.committed[0] and tuple(world.positions[0]) == (3, 5)
