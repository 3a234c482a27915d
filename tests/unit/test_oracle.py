"""The oracle is a true upper bound under "stay": it fills in an order that never seals."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.learn.evaluate import run_episode
from mapf.world.grid import CommitRule, GridWorld, WorldConfig
from mapf.world.oracle import OraclePolicy
from mapf.world.seal import FillOrder, commit_depth, locally_simple, safe_to_block


def ring(size: int, outer: float, thickness: int = 2) -> np.ndarray:
    """A closed ring `thickness` cells thick (Chebyshev distance, so it has no diagonal gaps)."""
    rr, cc = np.mgrid[0:size, 0:size]
    d = np.maximum(np.abs(rr - size // 2), np.abs(cc - size // 2))
    return (d <= outer) & (d > outer - thickness)


def disc(size: int, radius: float) -> np.ndarray:
    rr, cc = np.mgrid[0:size, 0:size]
    return (rr - size // 2) ** 2 + (cc - size // 2) ** 2 <= radius**2


def oracle_completion(
    goals: np.ndarray, rule: CommitRule, seed: int, steps: int = 400
) -> float:
    world = GridWorld(WorldConfig(k=2, max_steps=steps, commit_on=rule), seed=seed)
    return run_episode(world, goals, OraclePolicy(seed=seed), steps).completion


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("goals", [ring(30, 9), disc(30, 7)], ids=["ring", "disc"])
def test_oracle_fills_closed_rings_and_filled_discs_under_stay(goals: np.ndarray,
                                                               seed: int) -> None:
    assert oracle_completion(goals, "stay", seed) >= 0.98


def test_under_enter_the_same_ring_caps_every_policy() -> None:
    # Absorbed on entering, the ring's inner layer is reachable only from inside: the bound
    # that "stay" removes. The oracle still fills all it can reach.
    assert oracle_completion(ring(30, 9), "enter", 0) < 0.9


def test_locally_simple() -> None:
    free = np.ones((3, 3), dtype=bool)
    assert locally_simple(free, (1, 1))  # open space: always round it
    corridor = np.zeros((3, 3), dtype=bool)
    corridor[:, 1] = True
    assert not locally_simple(corridor, (1, 1))  # a 1-wide corridor: a cut
    corridor[:, 2] = True
    assert locally_simple(corridor, (1, 1))  # a 2-wide corridor: the other lane stays
    dead_end = np.zeros((3, 3), dtype=bool)
    dead_end[1, 1] = dead_end[0, 1] = True
    assert locally_simple(dead_end, (1, 1))


def test_safe_to_block_keeps_enough_agents_with_the_goals() -> None:
    # A ring with one gap at (5, 9): inside, 2 goals and no agent.
    goals_ring = ring(11, 4, thickness=1)
    free = ~goals_ring
    free[5, 9] = True
    inner_goals = np.zeros_like(free)
    inner_goals[5, 5] = inner_goals[4, 5] = True
    outside_agent = np.array([[0, 0]])
    assert not safe_to_block(free, inner_goals, outside_agent, (5, 9))
    two_inside = np.array([[5, 4], [6, 5]])
    assert safe_to_block(free, inner_goals, two_inside, (5, 9))
    assert safe_to_block(free, np.zeros_like(free), outside_agent, (5, 9))  # nothing inside


def test_fill_order_inner_layer_and_middle_first() -> None:
    goals = ring(15, 5)
    order = FillOrder(commit_depth(goals, np.zeros_like(goals)))
    ready = order.committable(goals, np.ones_like(goals))
    inner = ring(15, 4, thickness=1)
    assert ready[inner].all()
    # an outer cell waits while it is the way in to the inner cell beside it (corners do not)
    assert not ready[2, 7] and not ready[7, 12] and ready[3, 7] and ready[2, 2]
    # once the inner layer is full, the outer one may close
    ready = order.committable(goals & ~inner, ~inner)
    assert ready[goals & ~inner].all()
    blob = disc(15, 4)
    order = FillOrder(commit_depth(blob, np.zeros_like(blob)))
    ready = order.committable(blob, np.ones_like(blob))
    rim = blob & (order.depth == 1)
    assert ready[7, 7] and not ready[rim].all()  # the middle is free to go, the rim waits
