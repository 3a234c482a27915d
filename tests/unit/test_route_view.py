"""The route view: per move, closer along free cells to an open goal in view."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.learn.presets import get_preset
from mapf.learn.world_setup import view_fields
from mapf.world.grid import DOWN, LEFT, RIGHT, STAY, UP, GridWorld, WorldConfig
from mapf.world.route import ROUTE_FEATURES

MOVES = (UP, DOWN, LEFT, RIGHT)


def closer(w: GridWorld, agent: int) -> set[int]:
    feats = w.observe().features[agent, -ROUTE_FEATURES:]
    return {m for m, f in zip(MOVES, feats[:4], strict=True) if f}


def test_the_route_goes_round_a_wall_of_fixed_agents() -> None:
    """7 × 7: a goal at (1, 3) behind a row of agents at row 2, cols 1–5, that commit; the
    agent at (3, 3) is one cell from it as the crow flies, but its way goes round the row."""
    g = np.zeros((7, 7), dtype=bool)
    g[2, 1:6] = True  # goals the row's agents commit on
    g[1, 3] = True
    positions = [(2, c) for c in range(1, 6)] + [(3, 3)]
    w = GridWorld(WorldConfig(k=1, route_view=True), seed=0)
    w.reset(g, n_agents=len(positions), positions=np.array(positions))
    assert closer(w, 5) == {UP}  # nothing fixed yet: the row's own goal is one step up
    assert w.observe().features[5, -1] == 1.0  # a goal can be reached
    w.step(np.array([STAY] * 5 + [DOWN]))  # the row commits; agent 5 steps to (4, 3)
    assert w.committed[:5].all() and not w.committed[5]
    assert closer(w, 5) == {UP, LEFT, RIGHT}  # (3, 3) is on the way round, as are the sides
    assert w.observe().features[5, -1] == 1.0
    w.step(np.array([STAY] * 5 + [UP]))
    assert closer(w, 5) == {LEFT, RIGHT}  # straight up is a fixed agent


def test_no_reachable_goal_reads_as_no_move_and_unreachable() -> None:
    g = np.zeros((5, 5), dtype=bool)
    g[0, 0] = g[0, 1] = g[1, 0] = True
    w = GridWorld(WorldConfig(k=1, route_view=True), seed=0)
    w.reset(g, n_agents=3, positions=np.array([(0, 1), (1, 0), (3, 3)]))
    assert w.observe().features[2, -1] == 1.0
    w.step(np.array([STAY, STAY, STAY]))  # (0, 1) and (1, 0) commit: (0, 0) is fenced in
    assert w.committed[:2].all()
    assert w.observe().features[2, -ROUTE_FEATURES:].tolist() == [0, 0, 0, 0, 0]


def test_the_route_view_is_a_view_field_off_by_default_on_in_small() -> None:
    assert not WorldConfig().route_view and not get_preset("tiny").route_view
    assert get_preset("small").route_view and get_preset("small").far_pending  # measured
    cfg = get_preset("tiny").model_copy(update={"route_view": True})
    assert view_fields(cfg)["route_view"]
    plain = GridWorld(WorldConfig(k=2, far_scales=(5,)), seed=1)
    routed = GridWorld(WorldConfig(k=2, far_scales=(5,), route_view=True), seed=1)
    assert routed.obs_dim == plain.obs_dim + ROUTE_FEATURES
    g = np.zeros((12, 12), dtype=bool)
    g[3:9, 3:9] = True
    obs = [w.reset(g, n_agents=20) for w in (plain, routed)]
    rng = np.random.default_rng(0)
    for _ in range(10):  # the same world, the other features unchanged
        assert np.array_equal(obs[0].features, obs[1].features[:, :-ROUTE_FEATURES])
        a = rng.integers(0, 5, 20)
        obs = [w.step(a).obs for w in (plain, routed)]


def test_the_route_baseline_follows_the_route_and_stays_on_a_goal() -> None:
    from mapf.world.baselines import make_baseline

    g = np.zeros((7, 7), dtype=bool)
    g[2, 1:6] = True
    g[1, 3] = True
    positions = [(2, c) for c in range(1, 6)] + [(4, 3)]
    w = GridWorld(WorldConfig(k=1, route_view=True), seed=0)
    obs = w.reset(g, n_agents=len(positions), positions=np.array(positions))
    policy = make_baseline("route", seed=0)
    policy.reset(w)
    first = policy.act(w, obs)
    assert (first[:5] == STAY).all() and first[5] == UP  # on goals: stay; else the way up
    obs = w.step(first).obs
    second = policy.act(w, obs)
    assert second[5] in (UP, LEFT, RIGHT)  # (3, 3) and the sides are on the way round
    with pytest.raises(ValueError, match="route view"):
        plain = GridWorld(WorldConfig(k=1), seed=0)
        policy.act(plain, plain.reset(g))
