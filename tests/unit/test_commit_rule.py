"""The commit rule (DESIGN §3): STAY commits under "stay", entering commits under "enter"."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mapf.cli import main
from mapf.commands.eval_cmd import commit_rule
from mapf.commands.evaluation import default_goals_range
from mapf.learn.presets import get_preset
from mapf.learn.world_setup import centred_in, sample_training_episode, world_config
from mapf.rundir import SETTINGS, RunDir, load_settings
from mapf.world.grid import DOWN, LEFT, RIGHT, STAY, UP, GridWorld, WorldConfig


def strip(goals: list[int], agents: list[int], width: int = 6, **cfg: float | str) -> GridWorld:
    """A 1 × width world: goals and agents at the given columns."""
    g = np.zeros((1, width), dtype=bool)
    g[0, goals] = True
    w = GridWorld(WorldConfig(k=1, **cfg), seed=0)  # type: ignore[arg-type]
    w.reset(g, n_agents=len(agents), positions=np.array([[0, c] for c in agents]))
    return w


def act(*a: int) -> np.ndarray:
    return np.array(a, dtype=np.int64)


def test_stay_is_the_default_rule() -> None:
    assert WorldConfig().commit_on == "stay"
    assert get_preset("small").commit_on == "stay"
    with pytest.raises(ValueError, match="commit_on"):
        WorldConfig(commit_on="touch")  # type: ignore[arg-type]


def test_stay_on_an_uncovered_own_goal_commits_and_pays_once() -> None:
    w = strip([2], [1])
    r = w.step(act(RIGHT))  # onto the goal: no commit yet
    assert not r.committed[0] and r.rewards.tolist() == pytest.approx([-0.05])
    r = w.step(act(STAY))
    assert r.newly_committed.tolist() == [True] and r.rewards.tolist() == [10.0]
    assert w.covered[0, 2] and w.completion() == 1.0 and r.done and not r.truncated


def test_committed_agent_earns_nothing_more_and_never_moves() -> None:
    w = strip([2, 5], [2, 0])
    assert w.step(act(STAY, RIGHT)).rewards.tolist() == pytest.approx([10.0, -0.05])
    for a in (LEFT, RIGHT, STAY):
        r = w.step(act(a, STAY))
        assert r.rewards[0] == 0.0 and not r.newly_committed[0]
        assert tuple(w.positions[0]) == (0, 2)


def test_walking_across_goals_does_not_commit() -> None:
    w = strip([1, 2, 3], [0])
    for col in (1, 2, 3, 4):
        r = w.step(act(RIGHT))
        assert tuple(w.positions[0]) == (0, col) and not r.committed[0]
    assert w.completion() == 0.0


def test_a_blocked_move_that_ends_on_a_goal_does_not_commit() -> None:
    w = strip([0], [0])  # on the goal at the wall; the move LEFT is blocked
    r = w.step(act(LEFT))
    assert r.collisions == 1 and not r.committed[0]


def test_stay_on_another_teams_goal_does_not_commit() -> None:
    goals = np.array([[1, -1, 0]])
    w = GridWorld(WorldConfig(k=1, n_teams=2), seed=0)
    w.reset(goals, n_agents=[1, 1], positions=np.array([[0, 0], [0, 2]]))
    r = w.step(act(STAY, STAY))  # team 0 stands on team 1's goal and vice versa
    assert not r.newly_committed.any()


def test_enter_commits_on_entering_whatever_the_action_next() -> None:
    w = strip([1, 2], [0], commit_on="enter")
    r = w.step(act(RIGHT))
    assert r.newly_committed.tolist() == [True] and r.rewards.tolist() == [10.0]
    w.step(act(RIGHT))
    assert tuple(w.positions[0]) == (0, 1)  # absorbed: the goal behind it stays open


def test_two_rules_differ_only_in_when_agents_commit() -> None:
    """Same seed, same random actions that never STAY: under "enter" agents commit, under
    "stay" nobody does, and while nobody has committed both worlds move agents alike."""
    rng = np.random.default_rng(3)
    goals = rng.random((12, 12)) < 0.1
    worlds = {r: GridWorld(WorldConfig(k=2, commit_on=r), seed=5) for r in ("stay", "enter")}
    for w in worlds.values():
        w.reset(goals, n_agents=10)
    for _ in range(30):
        a = rng.choice([UP, DOWN, LEFT, RIGHT], size=10)
        stay, enter = worlds["stay"], worlds["enter"]
        same = (stay.positions == enter.positions).all()
        stay.step(a)
        enter.step(a)
        if same and not enter.committed.any():
            assert (stay.positions == enter.positions).all()
    assert not worlds["stay"].committed.any() and worlds["enter"].committed.any()


@pytest.mark.parametrize(("moves", "reward"), [
    ((RIGHT,), 8.0),          # the goal beyond, along the move, is still open
    ((RIGHT, RIGHT), 10.0),   # the deeper goal: nothing open beyond
    ((), 10.0),               # no move before the commit: no direction, no penalty
])
def test_shallow_commit_penalty(moves: tuple[int, ...], reward: float) -> None:
    w = strip([1, 2], [0] if moves else [1], shallow_commit_penalty=2.0)
    for m in moves:
        w.step(act(m))
    assert w.step(act(STAY)).rewards.tolist() == [reward]


def test_shallow_penalty_is_off_by_default_and_under_enter() -> None:
    w = strip([1, 2], [0])
    w.step(act(RIGHT))
    assert w.step(act(STAY)).rewards.tolist() == [10.0]
    w = strip([1, 2], [0], commit_on="enter", shallow_commit_penalty=2.0)
    assert w.step(act(RIGHT)).rewards.tolist() == [10.0]


def ring_world(positions: list[tuple[int, int]], **cfg: float | str) -> GridWorld:
    """7 × 7: the outline of a 5 × 5 square of goals with one more goal at its centre."""
    g = np.zeros((7, 7), dtype=bool)
    g[1:6, 1:6] = True
    g[2:5, 2:5] = False
    g[3, 3] = True
    w = GridWorld(WorldConfig(k=1, **cfg), seed=0)  # type: ignore[arg-type]
    w.reset(g, n_agents=len(positions), positions=np.array(positions))
    return w


def test_fill_order_penalty_holds_the_ring_until_its_inside_is_full() -> None:
    # (1, 3) is the only way in to the cell below it, and so to the open centre; the corner
    # (1, 1) leads nowhere deeper; the centre is the deepest goal.
    w = ring_world([(1, 3), (1, 1), (3, 3)], fill_order_penalty=3.0)
    assert w.step(act(STAY, STAY, STAY)).rewards.tolist() == [7.0, 10.0, 10.0]
    w = ring_world([(1, 3), (3, 3)], fill_order_penalty=3.0)
    assert w.step(act(LEFT, STAY)).rewards.tolist() == pytest.approx([-0.05, 10.0])
    w.step(act(RIGHT, STAY))  # back onto (1, 3); moving never commits
    assert w.step(act(STAY, STAY)).rewards.tolist() == [10.0, 0.0]  # now it is due


def test_fill_order_penalty_is_off_by_default_and_under_enter() -> None:
    assert ring_world([(1, 3), (3, 3)]).step(act(STAY, STAY)).rewards.tolist() == [10.0, 10.0]
    w = ring_world([(1, 2), (3, 3)], commit_on="enter", fill_order_penalty=3.0)
    assert w.step(act(RIGHT, STAY)).rewards.tolist() == [10.0, 10.0]
    with pytest.raises(ValueError, match="penalties"):
        WorldConfig(fill_order_penalty=-1.0)


def test_run_directories_without_the_rule_load_as_enter(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run", get_preset("tiny"))
    run.close()
    assert load_settings(run.path).commit_on == "stay"
    data = json.loads((run.path / SETTINGS).read_text())
    del data["config"]["commit_on"]
    (run.path / SETTINGS).write_text(json.dumps(data))
    cfg = load_settings(run.path)
    assert cfg.commit_on == "enter" and world_config(cfg).commit_on == "enter"


def test_commit_rule_resolution() -> None:
    tiny = get_preset("tiny")
    enter = tiny.model_copy(update={"commit_on": "enter"})
    assert commit_rule(None, enter) == "enter"
    assert commit_rule("stay", enter) == "stay"
    assert commit_rule(None, None) == "stay"


def test_eval_commit_on_overrides_the_runs_rule(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "old", get_preset("tiny"))
    run.close()
    data = json.loads((run.path / SETTINGS).read_text())
    del data["config"]["commit_on"]  # a run from before the rule was a setting
    (run.path / SETTINGS).write_text(json.dumps(data))
    for flag, expect in (([], "enter"), (["--commit-on", "stay"], "stay")):
        out = tmp_path / f"{expect}.json"
        args = ["eval", str(run.path), "--policy", "greedy", "--shape", "x", "--episodes", "1",
                "--json", str(out), *flag]
        assert main(args) == 0
        assert json.loads(out.read_text())["commit_on"] == expect


def test_training_draws_scale_density_bodies_and_length() -> None:
    cfg = get_preset("tiny").model_copy(update={
        "size_min": 20, "size_max": 40, "goals_max": 300, "density_min": 0.02,
        "density_max": 0.05, "extra_agents_max": 0.5, "steps_per_side": 3.0,
    })
    rng = np.random.default_rng(0)
    for _ in range(30):
        layout = sample_training_episode(cfg, rng)
        side = layout.goals.shape[0]
        n_goals = int(layout.goals.sum())
        assert 20 <= side <= 40
        assert 0.02 * side * side - 1 <= n_goals <= 0.05 * side * side + 1
        assert isinstance(layout.n_agents, int)
        assert n_goals <= layout.n_agents <= round(1.5 * n_goals)
        assert layout.max_steps == max(cfg.max_steps, round(3.0 * side))


def test_centred_in_puts_a_square_pattern_in_the_middle() -> None:
    pattern = np.ones((4, 4), dtype=bool)
    out = centred_in(pattern, 10)
    assert out.sum() == 16 and out[3:7, 3:7].all()
    assert np.array_equal(centred_in(pattern, 4), pattern)


def outer_band_share(cfg_update: dict[str, float], seed: int = 1) -> float:
    """Share of the goals of 60 training draws that lie in the grid's outer quarter band."""
    cfg = get_preset("small").model_copy(update=cfg_update)
    rng = np.random.default_rng(seed)
    inside = total = 0
    for _ in range(60):
        goals = sample_training_episode(cfg, rng).goals
        q = goals.shape[0] // 4
        total += int(goals.sum())
        inside += int(goals[q:-q, q:-q].sum())
    return 1.0 - inside / total


def test_pattern_extent_draws_the_goals_in_a_centred_square() -> None:
    # With canvases of a third of the side or more, centred, few goals reach the outer band;
    # over the whole grid (the default) a large share of them do.
    assert outer_band_share({"pattern_extent_min": 0.34}) < 0.5 * outer_band_share({})
    whole = get_preset("small")  # 1.0 draws nothing extra: old runs keep their random stream
    a = sample_training_episode(whole, np.random.default_rng(2)).goals
    b = sample_training_episode(whole.model_copy(update={"pattern_extent_min": 1.0}),
                                np.random.default_rng(2)).goals
    assert np.array_equal(a, b)


def test_held_out_patterns_follow_the_training_densities() -> None:
    cfg = get_preset("tiny").model_copy(update={"density_min": 0.02, "density_max": 0.06})
    assert default_goals_range(cfg, 24) == (12, 35)
    assert default_goals_range(cfg, 150) == (450, 1350)
    plain = get_preset("tiny")  # no densities: the goal counts scale with the area
    assert default_goals_range(plain, plain.eval_size) == (plain.goals_min, plain.goals_max)


def test_committed_as_wall_marks_committed_agents_in_the_wall_channel() -> None:
    goals = np.zeros((5, 5), dtype=bool)
    goals[2, 2] = True
    seen = {}
    for flag in (False, True):
        world = GridWorld(WorldConfig(k=1, commit_on="stay", committed_as_wall=flag), seed=0)
        world.reset(goals, n_agents=2, positions=np.array([[2, 2], [2, 1]]))
        obs = world.step(np.array([STAY, STAY])).obs
        assert world.committed.tolist() == [True, False]
        # Agent 1 looks right at the committed agent: centre (1, 1), the goal cell at (1, 2).
        seen[flag] = obs.spatial[1, 1, :, 1, 2]  # frame t: walls, own agents, own goals
        # The standing, uncommitted agent 1 is never a wall in agent 0's view.
        assert not obs.spatial[0, 1, 0, 1, 0]
    assert seen[False].tolist() == [False, True, False]
    assert seen[True].tolist() == [True, True, False]
