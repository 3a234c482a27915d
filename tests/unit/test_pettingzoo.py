"""The PettingZoo ParallelEnv adapter: API conformance, flat observations, agent lifecycle."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from mapf.world.grid import RIGHT, STAY, WorldConfig
from mapf.world.pettingzoo_env import MapfParallelEnv, parallel_env
from mapf.world.render import render_frame


def line_pattern(rng: np.random.Generator) -> np.ndarray:
    """Two goals on a 1 x 4 strip: agents placed at random, so some commit quickly."""
    g = np.zeros((1, 4), dtype=bool)
    g[0, 0] = g[0, 3] = True
    return g


def two_team_pattern(rng: np.random.Generator) -> np.ndarray:
    g = np.full((8, 8), -1)
    cells = rng.choice(64, size=10, replace=False)
    g.reshape(-1)[cells] = np.arange(10) % 2
    return g


@pytest.mark.parametrize(
    ("config", "pattern"),
    [
        (WorldConfig(k=2, max_steps=60), None),
        (WorldConfig(k=1, n_teams=2, max_steps=40), two_team_pattern),
        (WorldConfig(k=1, max_steps=30), line_pattern),
        (WorldConfig(k=1, max_steps=30, commit_on="enter"), line_pattern),
    ],
)
def test_parallel_api_test_passes(config: WorldConfig, pattern: object) -> None:
    env = MapfParallelEnv(config, pattern, seed=0)  # type: ignore[arg-type]
    parallel_api_test(env, num_cycles=100)


def test_observations_are_flat_world_observations_inside_the_space() -> None:
    env = MapfParallelEnv(WorldConfig(k=2, max_steps=20), seed=1)
    obs, infos = env.reset(seed=3)
    w = env.world
    wobs = w.observe()
    assert set(obs) == set(env.agents) == {f"agent_{i}" for i in range(w.n_agents)}
    assert set(infos) == set(env.agents)
    for i, name in enumerate(env.agents):
        o = obs[name]
        assert o.dtype == np.float32 and o.shape == (w.obs_dim,)
        assert (o[:-9] == wobs.spatial[i].reshape(-1)).all()
        assert (o[-9:] == wobs.features[i]).all()
        assert env.observation_space(name).contains(o)
    assert env.action_space("agent_0").n == 5
    # the reward feature can reach commit_reward and -step_penalty and stays inside the space
    space = env.observation_space("agent_0")
    assert space.high[-4] == 10.0 and space.low[-4] == pytest.approx(-0.05)


def test_seeded_reset_is_reproducible() -> None:
    env = MapfParallelEnv(WorldConfig(k=1), seed=0)
    a, _ = env.reset(seed=42)
    pos_a = env.world.positions.copy()
    env.reset(seed=7)
    b, _ = env.reset(seed=42)
    assert (env.world.positions == pos_a).all()
    assert a.keys() == b.keys() and all((a[n] == b[n]).all() for n in a)


def test_committed_agents_leave_after_their_terminal_step() -> None:
    env = MapfParallelEnv(WorldConfig(k=1, max_steps=50, commit_on="enter"), line_pattern, seed=0)
    env.reset(options={"positions": np.array([[0, 1], [0, 2]])})
    assert env.agents == ["agent_0", "agent_1"]
    obs, rew, term, trunc, _ = env.step({"agent_0": 3, "agent_1": STAY})  # agent_0 goes left
    assert term == {"agent_0": True, "agent_1": False}
    assert trunc == {"agent_0": False, "agent_1": False}
    assert rew == pytest.approx({"agent_0": 10.0, "agent_1": -0.05})
    assert set(obs) == {"agent_0", "agent_1"}
    assert env.agents == ["agent_1"]
    obs, rew, term, trunc, _ = env.step({"agent_1": RIGHT})  # covers the last goal
    assert set(obs) == {"agent_1"} and term == {"agent_1": True}
    assert env.agents == []


def test_under_stay_an_agent_commits_by_staying_on_its_goal() -> None:
    env = MapfParallelEnv(WorldConfig(k=1, max_steps=50), line_pattern, seed=0,
                          render_mode="ansi")
    env.reset(options={"positions": np.array([[0, 1], [0, 2]])})
    _, rew, term, _, _ = env.step({"agent_0": 3, "agent_1": STAY})  # onto (0, 0): no commit
    assert env.render() == "+.0o"
    assert term == {"agent_0": False, "agent_1": False}
    assert rew == pytest.approx({"agent_0": -0.05, "agent_1": -0.05})
    _, rew, term, _, _ = env.step({"agent_0": STAY, "agent_1": STAY})
    assert term == {"agent_0": True, "agent_1": False}
    assert rew == pytest.approx({"agent_0": 10.0, "agent_1": -0.05})
    assert env.agents == ["agent_1"]
    assert env.render() == "*.0o"


def test_truncation_at_max_steps() -> None:
    env = MapfParallelEnv(WorldConfig(k=1, max_steps=3), line_pattern, seed=0)
    env.reset(options={"positions": np.array([[0, 1], [0, 2]])})
    for _ in range(2):
        _, _, term, trunc, _ = env.step({a: STAY for a in env.agents})
        assert not any(term.values()) and not any(trunc.values())
    _, _, term, trunc, _ = env.step({a: STAY for a in env.agents})
    assert trunc == {"agent_0": True, "agent_1": True}
    assert term == {"agent_0": False, "agent_1": False}
    assert env.agents == []


def test_uncommitted_agents_terminate_when_all_goals_are_covered() -> None:
    def one_goal(rng: np.random.Generator) -> np.ndarray:
        g = np.zeros((1, 3), dtype=bool)
        g[0, 0] = True
        return g

    env = MapfParallelEnv(WorldConfig(k=1, commit_on="enter"), one_goal, seed=0, n_agents=2)
    env.reset(options={"positions": np.array([[0, 1], [0, 2]])})
    _, _, term, trunc, _ = env.step({"agent_0": 3, "agent_1": STAY})
    assert term == {"agent_0": True, "agent_1": True}
    assert trunc == {"agent_0": False, "agent_1": False}
    assert env.agents == []


def test_render_ansi_and_bad_mode() -> None:
    env = MapfParallelEnv(WorldConfig(k=1), line_pattern, seed=0, render_mode="ansi")
    text = env.render()
    assert isinstance(text, str) and len(text) == 4
    assert text.count("0") + text.count("+") == 2  # + = standing on a goal, not committed
    assert MapfParallelEnv(WorldConfig(k=1), line_pattern, seed=0).render() is None
    with pytest.raises(ValueError):
        MapfParallelEnv(WorldConfig(k=1), line_pattern, render_mode="human")


def test_factory_and_defaults_follow_pettingzoo_conventions() -> None:
    parallel_api_test(parallel_env(), num_cycles=100)  # no arguments at all
    env = parallel_env(k=2, max_steps=15, seed=3)
    assert env.config == WorldConfig(k=2, max_steps=15)
    parallel_api_test(env, num_cycles=30)
    bare = MapfParallelEnv()  # working defaults: WorldConfig(), a random scattered pattern
    assert bare.agents and bare.config == WorldConfig()
    with pytest.raises(ValueError, match="either config or WorldConfig fields"):
        parallel_env(config=WorldConfig(), k=3)


def test_render_rgb_array_is_the_gif_frame() -> None:
    env = parallel_env(k=1, render_mode="rgb_array", pattern_fn=line_pattern, seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape[2] == 3
    w = env.world
    expected = render_frame(w.goal_team, w.covered, w.positions, w.teams, w.committed,
                            w.obstacles)
    assert np.array_equal(frame, np.asarray(expected))
    env.reset(options={"positions": np.array([[0, 1], [0, 2]])})
    before = env.render()
    assert isinstance(before, np.ndarray)
    env.step({"agent_1": RIGHT})  # onto the goal at (0, 3)
    moved = env.render()
    assert isinstance(moved, np.ndarray) and not np.array_equal(before, moved)
