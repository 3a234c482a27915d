"""Reference policies on one protocol: random walk, local greedy heuristic, omniscient oracle."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from mapf.world.grid import (
    ACTION_DELTAS,
    DOWN,
    LEFT,
    N_ACTIONS,
    RIGHT,
    STAY,
    UP,
    GridWorld,
    Observation,
)

# Channel indices of the observation (contract: 0 walls, 1 own agents, 2 own uncovered goals).
_WALL, _AGENTS, _GOALS = 0, 1, 2
_MOVES = np.array([UP, DOWN, LEFT, RIGHT], dtype=np.int64)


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


def _toward(dr: np.ndarray, dc: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The move that reduces the larger of |dr|, |dc| (ties broken at random); STAY at zero."""
    vertical = np.where(dr > 0, DOWN, UP)
    horizontal = np.where(dc > 0, RIGHT, LEFT)
    prefer_vertical = (np.abs(dr) > np.abs(dc)) | (
        (np.abs(dr) == np.abs(dc)) & (rng.random(dr.shape[0]) < 0.5)
    )
    action = np.where(prefer_vertical, vertical, horizontal)
    return np.where((dr == 0) & (dc == 0), STAY, action)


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
        seek = _toward(dr, dc, self.rng)
        # Wander: keep the heading; turn when the next cell is a wall or at random.
        delta = ACTION_DELTAS[self.heading]
        ahead_wall = frame[np.arange(n), _WALL, k + delta[:, 0], k + delta[:, 1]]
        turn = ahead_wall | (self.rng.random(n) < self.turn_prob)
        self.heading = np.where(turn, self.rng.choice(_MOVES, size=n), self.heading)
        return np.where(sees_goal, seek, self.heading)


class OraclePolicy:
    """Omniscient upper bound: optimal assignment on Manhattan distance, then shortest moves."""

    def __init__(self, seed: int = 0, reassign_every: int = 20) -> None:
        self.rng = np.random.default_rng(seed)
        self.reassign_every = reassign_every
        self.target = np.zeros((0, 2), dtype=np.int64)
        self.assigned = np.zeros(0, dtype=bool)
        self.last_pos = np.zeros((0, 2), dtype=np.int64)
        self.detour = np.zeros(0, dtype=bool)
        self.steps_since = 0

    def reset(self, world: GridWorld) -> None:
        self.target = world.positions.copy()
        self.assigned = np.zeros(world.n_agents, dtype=bool)
        self.last_pos = np.full_like(world.positions, -1)
        self.detour = np.zeros(world.n_agents, dtype=bool)
        self.steps_since = self.reassign_every  # assign on the first step

    def _assign(self, world: GridWorld) -> None:
        self.target = world.positions.copy()
        self.assigned[:] = False
        free_goal = (world.goal_team >= 0) & ~world.covered
        for team in np.unique(world.teams):
            agents = np.flatnonzero((world.teams == team) & ~world.committed)
            goals = np.argwhere(free_goal & (world.goal_team == team))
            if agents.size == 0 or goals.size == 0:
                continue
            pos = world.positions[agents]
            cost = np.abs(pos[:, None, :] - goals[None, :, :]).sum(axis=2)
            rows, cols = linear_sum_assignment(cost)
            self.target[agents[rows]] = goals[cols]
            self.assigned[agents[rows]] = True
        self.steps_since = 0

    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        rows, cols = self.target[:, 0], self.target[:, 1]
        # A target is stale once another agent covered it (or it never was a goal).
        stale = world.covered[rows, cols] | (world.goal_team[rows, cols] < 0)
        stale &= self.assigned & ~world.committed
        if self.steps_since >= self.reassign_every or stale.any():
            self._assign(world)
        self.steps_since += 1
        return self._route(world)

    def _route(self, world: GridWorld) -> np.ndarray:
        """Shortest moves that avoid cells blocked for good (walls, obstacles, committed agents)."""
        n = world.n_agents
        pos = world.positions
        delta = self.target - pos
        dr, dc = delta[:, 0], delta[:, 1]
        first = _toward(dr, dc, self.rng)
        vertical_first = np.isin(first, (UP, DOWN))
        other = np.where(vertical_first, np.where(dc > 0, RIGHT, LEFT), np.where(dr > 0, DOWN, UP))
        other_useful = np.where(vertical_first, dc != 0, dr != 0)
        side = np.where(vertical_first, self.rng.choice([LEFT, RIGHT], n),
                        self.rng.choice([UP, DOWN], n))
        options = np.stack([first, np.where(other_useful, other, side), side], axis=1)
        blocked = world.obstacles.copy()
        blocked[pos[world.committed, 0], pos[world.committed, 1]] = True
        nxt = pos[:, None, :] + ACTION_DELTAS[options]
        inside = ((nxt >= 0) & (nxt < (world.height, world.width))).all(axis=2)
        r = np.clip(nxt[..., 0], 0, world.height - 1)
        c = np.clip(nxt[..., 1], 0, world.width - 1)
        free = inside & ~blocked[r, c]
        # An agent that did not move last step (a moving agent was in the way) tries another
        # free option at random, so head-on meetings do not deadlock.
        stuck = (pos == self.last_pos).all(axis=1) & (self.rng.random(n) < 0.5)
        jitter = np.where(free, self.rng.random(free.shape), -1.0).argmax(axis=1)
        first_free = free.argmax(axis=1)
        pick = np.where(free.any(axis=1), np.where(stuck, jitter, first_free), 0)
        self.last_pos = pos.copy()
        action = options[np.arange(n), pick]
        no_progress = ~free[:, 0] & ~(free[:, 1] & other_useful)
        # Once every move toward its target is blocked for good, an agent goes round by BFS to
        # the nearest uncovered goal from then on (a direct move would lead it straight back).
        self.detour |= no_progress & ((dr != 0) | (dc != 0))
        self.detour &= ~world.committed
        if self.detour.any():
            action[self.detour] = _downhill(world, blocked, np.flatnonzero(self.detour))
        return np.where((dr == 0) & (dc == 0), STAY, action)


def _downhill(world: GridWorld, blocked: np.ndarray, agents: np.ndarray) -> np.ndarray:
    """Moves down the BFS distance field to the nearest uncovered goal, around blocked cells."""
    h, w = world.height, world.width
    goals = (world.goal_team >= 0) & ~world.covered
    big = h * w + 1
    dist = np.where(goals, 0, big)
    passable = ~blocked | goals
    frontier = goals
    level = 0
    while frontier.any():  # one vectorised dilation per distance level
        level += 1
        grow = np.zeros_like(frontier)
        grow[1:] |= frontier[:-1]
        grow[:-1] |= frontier[1:]
        grow[:, 1:] |= frontier[:, :-1]
        grow[:, :-1] |= frontier[:, 1:]
        frontier = grow & passable & (dist == big)
        dist[frontier] = level
    pad = np.pad(dist, 1, constant_values=big)
    pos = world.positions[agents] + 1
    around = np.stack([pad[pos[:, 0] + dr, pos[:, 1] + dc] for dr, dc in ACTION_DELTAS[1:]], 1)
    return _MOVES[around.argmin(axis=1)]


def make_baseline(name: str, seed: int = 0) -> Policy:
    """Build a reference policy by name."""
    policies: dict[str, type[RandomPolicy] | type[GreedyPolicy] | type[OraclePolicy]] = {
        "random": RandomPolicy,
        "greedy": GreedyPolicy,
        "oracle": OraclePolicy,
    }
    if name not in policies:
        raise ValueError(f"unknown policy {name!r}; choose one of {sorted(policies)}")
    return policies[name](seed=seed)
