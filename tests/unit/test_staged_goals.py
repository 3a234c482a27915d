"""Staged goals: an open goal is in view only once its turn in the fill order has come."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.learn.presets import get_preset
from mapf.learn.world_setup import view_fields, world_config
from mapf.world.grid import STAY, GridWorld, WorldConfig

GOAL = 2  # the own-goal channel of a one-team frame


def ring(positions: list[tuple[int, int]], **cfg: object) -> GridWorld:
    """7 × 7: the outline of a 5 × 5 square of goals with one more goal at its centre; k = 3,
    so an agent at the centre sees the whole grid."""
    g = np.zeros((7, 7), dtype=bool)
    g[1:6, 1:6] = True
    g[2:5, 2:5] = False
    g[3, 3] = True
    w = GridWorld(WorldConfig(k=3, staged_goals=True, **cfg), seed=0)  # type: ignore[arg-type]
    w.reset(g, n_agents=len(positions), positions=np.array(positions))
    return w


def goals_seen(w: GridWorld, agent: int) -> np.ndarray:
    """bool (7, 7): the goals agent `agent` (standing at the centre) sees in its window."""
    return w.observe().spatial[agent, 1, GOAL]


def test_a_ring_shows_its_ways_in_only_once_its_inside_is_full() -> None:
    w = ring([(3, 3), (0, 0)])
    seen = goals_seen(w, 0)
    # The four mid-side cells are each the only way in to the centre: hidden while it is open.
    assert not seen[1, 3] and not seen[3, 1] and not seen[5, 3] and not seen[3, 5]
    assert seen[1, 1] and seen[1, 2] and seen[3, 3]
    assert seen.sum() == 16 - 4 + 1
    # The goal count feature counts what the window shows.
    assert w.observe().features[0, 8] == pytest.approx(seen.sum() / 49)
    w.step(np.array([STAY, STAY]))  # the centre is covered: every ring cell is due now
    seen = goals_seen(w, 0)
    assert seen[1, 3] and seen[3, 1] and not seen[3, 3]
    assert seen.sum() == 16
    assert w.observe().features[0, 8] == pytest.approx(16 / 49)


def test_a_hidden_goal_still_commits_and_is_judged_by_the_fill_order() -> None:
    w = ring([(1, 3), (3, 3)], fill_order_penalty=3.0)
    assert not w.observe().spatial[1, 1, GOAL, 1, 3]  # agent 1 at the centre sees (1, 3) hidden
    assert w.step(np.array([STAY, STAY])).rewards.tolist() == [7.0, 10.0]
    assert w.committed.all() and w.completion() == pytest.approx(2 / 17)


def test_staging_changes_what_is_seen_only() -> None:
    """Same seed, same moves: the staged world's rewards, commits and positions are the plain
    world's; only the goal bits of the views differ."""
    rng = np.random.default_rng(1)
    g = np.zeros((16, 16), dtype=bool)
    g[3:13, 3:13] = True
    g[5:11, 5:11] = False
    g[7:9, 7:9] = True
    worlds = [GridWorld(WorldConfig(k=2, far_scales=(5,), staged_goals=s), seed=3)
              for s in (False, True)]
    obs = [w.reset(g, n_agents=60) for w in worlds]
    differ = 0
    for _ in range(40):
        a = rng.integers(0, 5, 60)
        plain, staged = (w.step(a) for w in worlds)
        assert np.array_equal(plain.rewards, staged.rewards)
        assert np.array_equal(plain.committed, staged.committed)
        assert np.array_equal(worlds[0].positions, worlds[1].positions)
        obs = [plain.obs, staged.obs]
        assert np.array_equal(obs[0].spatial[:, :, :GOAL], obs[1].spatial[:, :, :GOAL])
        # Staged views show a subset of the plain views' goals.
        assert not (obs[1].spatial[:, :, GOAL] & ~obs[0].spatial[:, :, GOAL]).any()
        differ += int((obs[0].spatial[:, 1, GOAL] != obs[1].spatial[:, 1, GOAL]).any())
    assert differ > 0
    shown = obs[1].spatial[:, 1, GOAL].reshape(60, -1).sum(1)
    assert np.allclose(obs[1].features[:, 8], shown / 25)


def test_staged_goals_is_a_view_field_off_by_default_on_in_small() -> None:
    assert WorldConfig().staged_goals is False and get_preset("tiny").staged_goals is False
    assert get_preset("small").staged_goals  # measured: docs/learning.md
    cfg = get_preset("tiny").model_copy(update={"staged_goals": True})
    assert view_fields(cfg)["staged_goals"] is True and world_config(cfg).staged_goals
    w = ring([(3, 3)], commit_on="enter")  # the rule does not matter to what is shown
    assert not goals_seen(w, 0)[1, 3] and goals_seen(w, 0)[1, 1]


def test_the_pending_view_shows_what_staging_hides_from_the_far_view() -> None:
    """Due (far view) and pending (pending view) goals add up, block by block, to the open
    goals an unstaged far view counts; the world steps the same with it."""
    rng = np.random.default_rng(2)
    g = np.zeros((20, 20), dtype=bool)
    g[4:16, 4:16] = True
    g[6:14, 6:14] = False
    g[9:11, 9:11] = True
    scales = (3, 7)
    plain = GridWorld(WorldConfig(k=2, far_scales=scales), seed=5)
    staged = GridWorld(WorldConfig(k=2, far_scales=scales, staged_goals=True, far_pending=True),
                       seed=5)
    assert staged.obs_dim == plain.obs_dim + 9 * len(scales)
    obs = [w.reset(g, n_agents=50) for w in (plain, staged)]
    hidden_seen = 0
    for _ in range(30):
        feats = [o.features for o in obs]
        for i in range(len(scales)):
            base = 9 + 18 * i
            open_all = feats[0][:, base:base + 9] ** 2
            due = feats[1][:, base:base + 9] ** 2
            pending = feats[1][:, 9 + 18 * len(scales) + 9 * i:][:, :9] ** 2
            assert np.allclose(due + pending, open_all, atol=1e-5)
            hidden_seen += int((pending > 0).any())
        a = rng.integers(0, 5, 50)
        results = [w.step(a) for w in (plain, staged)]
        assert np.array_equal(results[0].rewards, results[1].rewards)
        obs = [r.obs for r in results]
    assert hidden_seen > 0


def test_far_pending_needs_staged_goals_and_the_far_view() -> None:
    with pytest.raises(ValueError, match="far_pending"):
        WorldConfig(far_scales=(5,), far_pending=True)
    with pytest.raises(ValueError, match="far_pending"):
        get_preset("tiny").model_validate({**get_preset("tiny").model_dump(), "far_pending": True})
    cfg = get_preset("small").model_copy(update={"far_pending": True})
    assert view_fields(cfg)["far_pending"] and world_config(cfg).far_pending
