"""Reference policies on one protocol: random walk, local greedy heuristic, omniscient oracle."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from mapf.world.grid import ACTION_DELTAS, N_ACTIONS, STAY, GridWorld, Observation
from mapf.world.oracle import MOVES as _MOVES
from mapf.world.oracle import OraclePolicy, toward
from mapf.world.route import ROUTE_FEATURES

__all__ = ["GreedyPolicy", "OraclePolicy", "Policy", "RandomPolicy", "RoutePolicy",
           "make_baseline"]

# Channel indices of the observation (contract: 0 walls, 1 own agents, 2 own uncovered goals).
_WALL, _AGENTS, _GOALS = 0, 1, 2


class Policy(Protocol):
    """Anything that picks one action per agent each step."""

    def reset(self, world: GridWorld) -> None: ...

    def act(self, world: GridWorld, obs: Observation) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random actions: the random-walk lower bound."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, world: GridWorld) -> None:
        pass

    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        return self.rng.integers(0, N_ACTIONS, size=world.n_agents)


class GreedyPolicy:
    """Local heuristic from the observation alone: nearest visible goal, else wander on."""

    def __init__(self, seed: int = 0, turn_prob: float = 0.02) -> None:
        self.rng = np.random.default_rng(seed)
        self.turn_prob = turn_prob
        self.heading = np.zeros(0, dtype=np.int64)

    def reset(self, world: GridWorld) -> None:
        self.heading = self.rng.choice(_MOVES, size=world.n_agents)

    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        frame = obs.spatial[:, 1]
        n, _, side, _ = frame.shape
        k = side // 2
        offsets = np.arange(side) - k
        dist = np.abs(offsets)[:, None] + np.abs(offsets)[None, :]
        goals = frame[:, _GOALS].reshape(n, -1)
        masked = np.where(goals, dist.reshape(-1)[None, :], np.iinfo(np.int64).max)
        nearest = masked.argmin(axis=1)
        sees_goal = goals.any(axis=1)
        dr, dc = offsets[nearest // side], offsets[nearest % side]
        seek = toward(dr, dc, self.rng)
        # Wander: keep the heading; turn when the next cell is a wall or at random.
        delta = ACTION_DELTAS[self.heading]
        ahead_wall = frame[np.arange(n), _WALL, k + delta[:, 0], k + delta[:, 1]]
        turn = ahead_wall | (self.rng.random(n) < self.turn_prob)
        self.heading = np.where(turn, self.rng.choice(_MOVES, size=n), self.heading)
        return np.where(sees_goal, seek, self.heading)


class RoutePolicy(GreedyPolicy):
    """Greedy on the route view: STAY on a goal in view, else a move the route view marks as
    closer (one at random), else wander as greedy does. What a team reading the same features
    gets with no learning (the worlds of runs with `route_view`)."""

    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        if not world.config.route_view:
            raise ValueError("policy 'route' reads the route view: evaluate it with a run "
                             "trained with route_view (mapf suite RUN / mapf eval RUN)")
        wander = super().act(world, obs)
        closer = obs.features[:, -ROUTE_FEATURES:-1] > 0  # UP, DOWN, LEFT, RIGHT
        pick = np.where(closer, self.rng.random(closer.shape), -1.0).argmax(axis=1) + 1
        k = obs.spatial.shape[-1] // 2
        on_goal = obs.spatial[:, 1, _GOALS, k, k]
        return np.where(on_goal, STAY, np.where(closer.any(axis=1), pick, wander))


def make_baseline(name: str, seed: int = 0) -> Policy:
    """Build a reference policy by name."""
    policies: dict[str, type[RandomPolicy] | type[GreedyPolicy] | type[OraclePolicy]] = {
        "random": RandomPolicy,
        "greedy": GreedyPolicy,
        "route": RoutePolicy,
        "oracle": OraclePolicy,
    }
    if name not in policies:
        raise ValueError(f"unknown policy {name!r}; choose one of {sorted(policies)}")
    return policies[name](seed=seed)
