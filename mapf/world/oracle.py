"""Omniscient upper bound: optimal assignment, shortest moves, and commits that never seal."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from mapf.world.grid import ACTION_DELTAS, DOWN, LEFT, RIGHT, STAY, UP, GridWorld, Observation
from mapf.world.seal import FillOrder, commit_depth, grid_distance, safe_to_block

MOVES = np.array([UP, DOWN, LEFT, RIGHT], dtype=np.int64)
REFUSED_STEPS = 10  # how long a goal whose commit would seal something stays no destination


def toward(dr: np.ndarray, dc: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The move that reduces the larger of |dr|, |dc| (ties broken at random); STAY at zero."""
    vertical = np.where(dr > 0, DOWN, UP)
    horizontal = np.where(dc > 0, RIGHT, LEFT)
    prefer_vertical = (np.abs(dr) > np.abs(dc)) | (
        (np.abs(dr) == np.abs(dc)) & (rng.random(dr.shape[0]) < 0.5)
    )
    action = np.where(prefer_vertical, vertical, horizontal)
    return np.where((dr == 0) & (dc == 0), STAY, action)


class OraclePolicy:
    """Sees everything: optimal assignment on Manhattan distance, shortest moves round what is
    blocked for good, and a commit only where it leaves every uncovered goal reachable by
    enough agents (`seal.safe_to_block`), so no goal is ever sealed off, under either rule."""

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
        self.order = FillOrder(commit_depth(world.goal_team >= 0, world.obstacles))
        # Goals whose commit the seal check refused lately: no destination for a while, so
        # the agents that would wait on them go and fill others (and leave a closing region).
        self.refused_until = np.zeros(world.goal_team.shape, dtype=np.int64)
        self.t = 0

    def _assign(self, world: GridWorld) -> None:
        self.target = world.positions.copy()
        self.assigned[:] = False
        free_goal = world.open_goals()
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
        self.t += 1
        # Once per step for both the routing and the commit gate: what is blocked for good,
        # which goals are open, and whose turn has come.
        blocked, open_goal = world.blocked_for_good(), world.open_goals()
        ready = self.order.committable(open_goal, ~blocked)
        action = self._route(world, blocked, ready)
        return self._gate(world, action, ready, ~blocked, open_goal)

    def _route(self, world: GridWorld, blocked: np.ndarray, ready: np.ndarray) -> np.ndarray:
        """Shortest moves that avoid cells blocked for good and, under "enter", every uncovered
        goal but the agent's own target (entering one would absorb it there)."""
        n = world.n_agents
        pos = world.positions
        delta = self.target - pos
        dr, dc = delta[:, 0], delta[:, 1]
        first = toward(dr, dc, self.rng)
        vertical_first = np.isin(first, (UP, DOWN))
        other = np.where(vertical_first, np.where(dc > 0, RIGHT, LEFT), np.where(dr > 0, DOWN, UP))
        other_useful = np.where(vertical_first, dc != 0, dr != 0)
        side = np.where(vertical_first, self.rng.choice([LEFT, RIGHT], n),
                        self.rng.choice([UP, DOWN], n))
        options = np.stack([first, np.where(other_useful, other, side), side], axis=1)
        nxt = pos[:, None, :] + ACTION_DELTAS[options]
        inside = ((nxt >= 0) & (nxt < (world.height, world.width))).all(axis=2)
        r = np.clip(nxt[..., 0], 0, world.height - 1)
        c = np.clip(nxt[..., 1], 0, world.width - 1)
        free = inside & ~blocked[r, c]
        if world.config.commit_on == "enter":
            goal = (world.goal_team[r, c] >= 0) & ~world.covered[r, c]
            at_target = (r == self.target[:, None, 0]) & (c == self.target[:, None, 1])
            free &= ~goal | at_target
        # An agent that did not move last step (a moving agent was in the way) tries another
        # free option at random, so head-on meetings do not deadlock.
        stuck = (pos == self.last_pos).all(axis=1) & (self.rng.random(n) < 0.5) & ~world.committed
        jitter = np.where(free, self.rng.random(free.shape), -1.0).argmax(axis=1)
        first_free = free.argmax(axis=1)
        pick = np.where(free.any(axis=1), np.where(stuck, jitter, first_free), 0)
        self.last_pos = pos.copy()
        action = options[np.arange(n), pick]
        no_progress = ~free[:, 0] & ~(free[:, 1] & other_useful)
        # Once every move toward its target is blocked for good, an agent goes round by BFS to
        # the nearest goal whose turn has come and that was not lately refused, from then on
        # (a direct move would lead it straight back).
        self.detour |= no_progress & ((dr != 0) | (dc != 0))
        self.detour &= ~world.committed
        ready = ready & (self.refused_until <= self.t)
        if self.detour.any():
            action[self.detour] = downhill(world, blocked, ready, np.flatnonzero(self.detour))
            # In a corridor two streams meet head on and nobody yields: a stuck agent on a
            # detour steps to a random free cell instead, half of the time.
            shake = np.flatnonzero(self.detour & stuck)
            action[shake] = [self._random_free_move(world, blocked, int(i)) for i in shake]
        # A detour ends on the nearest goal whose turn has come, which then becomes the agent's
        # own (it commits there if the gate allows; under "enter" entering it already did).
        at = (pos[:, 0], pos[:, 1])
        on_ready = ready[at] & (world.goal_team[at] == world.teams)
        settle = ((dr == 0) & (dc == 0)) | (self.detour & on_ready)
        return np.where(settle, STAY, action)

    def _gate(
        self, world: GridWorld, action: np.ndarray, ready: np.ndarray, free: np.ndarray,
        open_goal: np.ndarray,
    ) -> np.ndarray:
        """Hold back every commit out of fill order (`seal.FillOrder`) or that would seal a
        goal off; one at a time, so commits in the same step are checked against each other.
        `free` (not blocked for good) is updated in place as commits are accepted."""
        pos, teams = world.positions, world.teams
        live = ~world.committed
        cell = pos + ACTION_DELTAS[action]
        cell = np.clip(cell, 0, (world.height - 1, world.width - 1))
        own_goal = (world.goal_team[cell[:, 0], cell[:, 1]] == teams) & ~world.covered[
            cell[:, 0], cell[:, 1]]
        if world.config.commit_on == "stay":
            commits = live & (action == STAY) & own_goal
        else:
            commits = live & (action != STAY) & own_goal
        if not commits.any():
            return action
        moving = live.copy()
        for i in self.rng.permutation(np.flatnonzero(commits)):
            r, c = int(cell[i, 0]), int(cell[i, 1])
            goals = open_goal & (world.goal_team == teams[i]) & free
            goals[r, c] = False
            moving[i] = False
            others = pos[moving & (teams == teams[i])]
            if ready[r, c] and safe_to_block(free, goals, others, (r, c)):
                free[r, c] = False
            else:
                if ready[r, c]:
                    self.refused_until[r, c] = self.t + REFUSED_STEPS
                moving[i] = True
                action[i] = self._step_aside(world, free, i)
        return action

    def _step_aside(self, world: GridWorld, free: np.ndarray, i: int) -> int:
        """A move that does not commit agent i: under "stay" off its goal to a free cell, under
        "enter" staying where it is (not on a goal)."""
        if world.config.commit_on == "enter":
            return STAY
        return self._random_free_move(world, ~free, i)

    def _random_free_move(self, world: GridWorld, blocked: np.ndarray, i: int) -> int:
        """A random move of agent i onto a cell not blocked for good (STAY if there is none)."""
        nxt = world.positions[i] + ACTION_DELTAS[MOVES]
        ok = ((nxt >= 0) & (nxt < (world.height, world.width))).all(axis=1)
        ok[ok] = ~blocked[nxt[ok, 0], nxt[ok, 1]]
        return int(self.rng.choice(MOVES[ok])) if ok.any() else STAY


def downhill(
    world: GridWorld, blocked: np.ndarray, goals: np.ndarray, agents: np.ndarray
) -> np.ndarray:
    """Moves down the BFS distance field to the nearest of `goals`, around blocked cells."""
    dist = grid_distance(goals, ~blocked | goals)
    big = dist.size + 1
    pad = np.pad(dist, 1, constant_values=big)
    pos = world.positions[agents] + 1
    around = np.stack([pad[pos[:, 0] + dr, pos[:, 1] + dc] for dr, dc in ACTION_DELTAS[1:]], 1)
    return MOVES[around.argmin(axis=1)]
