"""The grid world: simultaneous moves, permanent commits on own-team goals, windowed views."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mapf.world.config import (
    COMMIT_RULES,
    N_FEATURES,
    CommitRule,
    WorldConfig,
    n_channels,
    n_features,
)
from mapf.world.extra_views import ExtraViews, WorldView
from mapf.world.moves import parse_layout, place_agents, resolve_moves
from mapf.world.observe import ObsBuilder, frame_buffer
from mapf.world.seal import FillOrder, commit_depth

__all__ = [  # the world's settings live in `config`; callers import them from here too
    "ACTION_DELTAS", "COMMIT_RULES", "DOWN", "LEFT", "N_ACTIONS", "N_FEATURES", "RIGHT", "STAY",
    "UP", "CommitRule", "GridWorld", "Observation", "StepResult", "WorldConfig", "n_channels",
    "n_features",
]

N_ACTIONS = 5
STAY, UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3, 4
ACTION_DELTAS = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
ACTION_DELTAS.flags.writeable = False


@dataclass
class Observation:
    """Every agent's view: spatial frames t-1 and t, and the feature vector."""

    spatial: np.ndarray  # bool (n, 2, C, V, V); [:, 0] = frame t-1, [:, 1] = frame t
    features: np.ndarray  # float32 (n, n_features(config))


@dataclass
class StepResult:
    """What one step produced, for all n agents."""

    obs: Observation
    rewards: np.ndarray  # float32 (n,)
    committed: np.ndarray  # bool (n,): committed at or before this step
    newly_committed: np.ndarray  # bool (n,)
    done: bool
    truncated: bool  # done only because t >= max_steps
    collisions: int  # moves blocked this step (lost a contest, swap, target occupied/wall)


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


class GridWorld:
    """Vectorised multi-agent grid: `reset` starts an episode, `step` moves all agents at once."""

    def __init__(self, config: WorldConfig, seed: int | None = None) -> None:
        self.config = config
        self.rng = np.random.default_rng(seed)
        self.height = 0
        self.width = 0
        self.n_agents = 0
        self.t = 0
        self._k = config.k
        self._side = 2 * config.k + 1
        self._n_channels = n_channels(config.n_teams)
        self._pad = max(config.k, 1)  # >= 1 so every move target lies inside the padded grid
        self._stay_commits = config.commit_on == "stay"
        self._max_steps = config.max_steps
        self._ready = False
        # Empty state until the first reset, so the read-only views work from the start.
        self._pos = np.zeros((0, 2), dtype=np.int64)  # (row, col) per agent, while _pos_ok
        self._pos_ok = True
        self._teams = np.zeros(0, dtype=np.int64)
        self._committed = np.zeros(0, dtype=bool)
        self._goal_team = np.full((0, 0), -1, dtype=np.int64)
        self._obstacles = np.zeros((0, 0), dtype=bool)
        self._covered_pad = np.zeros((0, 0), dtype=bool)
        self._team_goals = np.zeros(config.n_teams, dtype=np.int64)
        self._n_goals = 0
        self._n_covered = 0
        self._fill_order: FillOrder | None = None
        self._extra = ExtraViews(config)  # the features beyond the paper's nine, if any
        self._penalise_order = False  # fill_order_penalty applies (it needs `_fill_order`)
        self._due = np.zeros((0, 0), dtype=bool)  # `_due_goals`, as of `_due_at` covered goals
        self._due_at = -1
        self._shown_flat = np.zeros(0, dtype=bool)  # staged: padded flat goals in the views

    @property
    def obs_dim(self) -> int:
        """Length of the flat network input: both frames' bits, then the features."""
        return 2 * self._n_channels * self._side * self._side + n_features(self.config)

    # ----------------------------------------------------------------------------- episode
    def reset(
        self,
        goals: np.ndarray,
        n_agents: int | Sequence[int] | None = None,
        obstacles: np.ndarray | None = None,
        *,
        positions: np.ndarray | None = None,
        max_steps: int | None = None,
    ) -> Observation:
        """Start an episode on `goals` (int team grid or bool mask = team 0), agents at random.

        `n_agents` is per team: an int gives every team that many, a sequence one count per team,
        None one agent per goal of that team. `positions` (int (n, 2), agents ordered by team)
        replaces the random placement, for scripted scenarios and tests. `max_steps` replaces
        the config's episode length for this episode. Raises ValueError on inconsistent input.
        """
        if max_steps is not None and max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self._max_steps = max_steps or self.config.max_steps
        n_teams = self.config.n_teams
        goal_team, blocked, counts = parse_layout(goals, n_agents, obstacles, n_teams)
        h, w = goal_team.shape
        n = int(counts.sum())
        self.height, self.width, self.n_agents, self.t = h, w, n, 0
        pad = self._pad
        hp, wp = h + 2 * pad, w + 2 * pad
        self._wp = wp
        self._obstacles = blocked.copy()
        self._goal_team = goal_team
        self._teams = np.repeat(np.arange(n_teams, dtype=np.int64), counts)
        start = place_agents(blocked, n, positions, self.rng)
        self._pos = np.stack(np.divmod(start, w), axis=1).astype(np.int64)
        self._pos_ok = True
        self._cells = (self._pos[:, 0] + pad) * wp + (self._pos[:, 1] + pad)

        walls = np.ones((hp, wp), dtype=bool)  # outside the grid is wall
        walls[pad : pad + h, pad : pad + w] = blocked
        self._walls_flat = walls.reshape(-1)
        goal_pad = np.full((hp, wp), -1, dtype=np.int64)
        goal_pad[pad : pad + h, pad : pad + w] = goal_team
        self._goal_flat = goal_pad.reshape(-1)
        self._covered_pad = np.zeros((hp, wp), dtype=bool)
        self._covered_flat = self._covered_pad.reshape(-1)
        self._n_goals = int((goal_team >= 0).sum())
        self._team_goals = np.bincount(goal_team[goal_team >= 0], minlength=n_teams)
        self._n_covered = 0
        # Team of each padded cell's goal while it is uncovered, else -1 (no team is -1): one
        # gather tells whether an agent stands on an open goal of its own team.
        self._open_team = self._goal_flat.copy()
        # (row, col) in the grid of each padded flat cell: positions follow the cells by a
        # gather, made only when something asks for them (`_positions`).
        self._cell_pos = np.stack(np.divmod(np.arange(hp * wp), wp), axis=1) - pad
        self._occ = np.full(hp * wp, -1, dtype=np.int64)
        self._occ[self._cells] = np.arange(n)
        self._claim = np.empty(hp * wp, dtype=np.int64)
        self._dflat = np.array([0, -wp, wp, -1, 1], dtype=np.int64)  # ACTION_DELTAS, flattened

        self._obs = ObsBuilder(self._k, pad, n_teams, walls, goal_pad)
        self._fill_order = None  # built per episode only when needed (a BFS + levels)
        self._penalise_order = bool(self.config.fill_order_penalty) and self._stay_commits
        staged = self.config.staged_goals
        depth = np.zeros((0, 0), dtype=np.int64)
        if self.config.far_depth or self._penalise_order or staged:  # one BFS an episode
            depth = commit_depth(goal_team >= 0, blocked)
            self._fill_order = FillOrder(depth) if self._penalise_order or staged else None
            # Unreachable cells (H·W + 1) read as the deepest level for the depth view.
            reach = depth <= depth.size
            depth = np.where(reach, depth, depth[reach].max(initial=0))
        self._extra.reset(depth)  # its tables are stale
        self._obs.place_agents(self._cells, self._teams)
        self._due_at = -1
        self._committed = np.zeros(n, dtype=bool)
        if staged:  # the builder starts with every goal in view
            self._shown_flat = self._goal_flat >= 0
            self._restage()
        self._last_action = np.full(n, STAY, dtype=np.int64)
        self._last_reward = np.zeros(n, dtype=np.float32)
        # Per padded cell: the row/(H-1), col/(W-1) features (a gather per step, not a division).
        div = np.array([max(h - 1, 1), max(w - 1, 1)], dtype=np.float64)
        self._pos_feat = (self._cell_pos / div).astype(np.float32).T.copy()  # (2, Hp·Wp)
        self._onehot_at = np.arange(n) * n_features(self.config)  # flat index of each row
        spatial = frame_buffer(n, self._n_channels, self._side)
        self._obs.frames(self._cells, self._teams, spatial[:, 1])
        spatial[:, 0] = spatial[:, 1]  # at reset frame t-1 = frame t (written after frame t)
        self._ready = True
        self._now = self._observation(spatial)
        return self._now

    def step(self, actions: np.ndarray) -> StepResult:
        """Move every uncommitted agent at once, commit per `commit_on`, observe."""
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        n = self.n_agents
        act = np.asarray(actions)
        if act.shape != (n,) or (n and act.dtype.kind not in "iu"):
            raise ValueError(f"actions must be int ({n},), got {act.dtype} {act.shape}")
        act = act.astype(np.int64, copy=False)
        if n and act.view(np.uint64).max() >= N_ACTIONS:  # a negative action wraps to huge
            raise ValueError(f"actions must lie in [0, {N_ACTIONS})")
        cfg = self.config
        was = self._committed
        act = np.where(was, STAY, act)  # committed agents never move; a new array
        cells = self._cells
        target = cells + self._dflat[act]
        target = np.where(self._walls_flat[target], cells, target)  # walls and obstacles: stay
        moving = resolve_moves(cells, target, self._occ, self._claim, self.rng)
        # Every mover chose a move (STAY is 0), so the blocked ones are the difference.
        collisions = int(np.count_nonzero(act)) - int(np.count_nonzero(moving))
        movers = np.flatnonzero(moving)
        if movers.size:
            old, new = cells[movers], target[movers]
            self._occ[old] = -1
            self._occ[new] = movers
            cells[movers] = new
            self._pos_ok = False
            self._obs.move_agents(old, new, self._teams[movers])

        # Commit: uncommitted agents on an uncovered goal of their own team (under "stay" only
        # those that chose STAY). Two agents never share a cell, so a goal is claimed once.
        newly = (self._open_team[cells] == self._teams) & ~was
        if self._stay_commits:
            newly &= act == STAY
        rewards = np.where(was, np.float32(0), np.float32(-cfg.step_penalty))
        fresh = np.flatnonzero(newly)
        committed = was
        if fresh.size:
            committed = was | newly
            rewards[fresh] = cfg.commit_reward
            if self._penalise_order:  # judged on the state before this step's commits
                due = self._due_goals()
                rows, cols = self._positions()[fresh].T
                rewards[fresh] -= cfg.fill_order_penalty * ~due[rows, cols]
            self._covered_flat[cells[fresh]] = True
            self._open_team[cells[fresh]] = -1
            self._n_covered += int(fresh.size)
            if cfg.shallow_commit_penalty and self._stay_commits:
                rewards[fresh] -= cfg.shallow_commit_penalty * self._shallow(fresh)
            if not cfg.staged_goals:  # staged: `_restage` below takes them out of view
                self._obs.hide_goals(cells[fresh], self._teams[fresh])
            if cfg.committed_as_wall:
                self._obs.mark_walls(cells[fresh])
        self._committed = committed
        if fresh.size and cfg.staged_goals:
            self._restage()
        self.t += 1
        self._last_action = act
        self._last_reward = rewards
        spatial = frame_buffer(n, self._n_channels, self._side)
        self._obs.frames(cells, self._teams, spatial[:, 1])  # frame t, written in place
        spatial[:, 0] = self._now.spatial.reshape(spatial.shape)[:, 1]  # then frame t-1
        self._now = self._observation(spatial)

        finished = self._n_covered == self._n_goals or bool(committed.all())
        timeout = self.t >= self._max_steps
        return StepResult(
            obs=self._now,
            rewards=rewards.copy(),
            committed=committed.copy(),
            newly_committed=newly,
            done=finished or timeout,
            truncated=timeout and not finished,
            collisions=collisions,
        )

    def _due_goals(self) -> np.ndarray:
        """bool (H, W): open goals whose turn has come in the fill order; it changes only on
        a commit, so it is recomputed only after one."""
        assert self._fill_order is not None
        if self._due_at != self._n_covered:
            self._due = self._fill_order.committable(self.open_goals(), ~self.blocked_for_good())
            self._due_at = self._n_covered
        return self._due

    def _restage(self) -> None:
        """Staged goals: show the open goals that came due, hide the ones no longer due."""
        p, h, w = self._pad, self.height, self.width
        due = np.zeros_like(self._covered_pad)
        due[p : p + h, p : p + w] = self._due_goals()
        due_flat = due.reshape(-1)
        hide = np.flatnonzero(self._shown_flat & ~due_flat)
        show = np.flatnonzero(due_flat & ~self._shown_flat)
        self._obs.hide_goals(hide, self._goal_flat[hide])
        self._obs.show_goals(show, self._goal_flat[show])
        self._shown_flat = due_flat

    def _shallow(self, agents: np.ndarray) -> np.ndarray:
        """bool (m,): the cell beyond each committing agent, along its last move, is still an
        uncovered goal of its team (goals covered in this same step count as covered)."""
        last = self._last_action[agents]
        beyond = self._cells[agents] + self._dflat[last]
        own = self._goal_flat[beyond] == self._teams[agents]
        return (last != STAY) & own & ~self._covered_flat[beyond]

    # ----------------------------------------------------------------------------- observation
    def observe(self) -> Observation:
        """The current observation of every agent (committed ones too); changes no state.

        Its arrays are read-only (the world builds frame t+1 from frame t's array): a caller
        that wants to write copies them."""
        if not self._ready:
            raise RuntimeError("call reset() before observe()")
        return self._now

    def _observation(self, spatial: np.ndarray) -> Observation:
        """Wrap `spatial` (n, 2, C, V·V) with the features of the current state, read-only."""
        n, v = self.n_agents, self._side
        feats = np.zeros((n, n_features(self.config)), dtype=np.float32)
        feats.reshape(-1)[self._onehot_at + self._last_action] = 1.0  # 1-D: a fast scatter
        feats[:, 5] = self._last_reward
        feats[:, 6] = self._pos_feat[0, self._cells]  # row/(H-1), col/(W-1): 1-D gathers
        feats[:, 7] = self._pos_feat[1, self._cells]
        np.divide(self._obs.goals_in_view(self._cells, self._teams), float(v * v),
                  out=feats[:, 8])
        if self._extra.width:
            feats[:, N_FEATURES:] = self._extra.features(WorldView(
                goal_team=self._goal_team, open_goals=self.open_goals,
                seen=self.goals_in_view, blocked=self.blocked_for_good,
                positions=self._positions(), teams=self._teams, committed=self._committed,
                n_covered=self._n_covered))
        spatial = spatial.reshape(n, 2, self._n_channels, v, v)
        spatial.flags.writeable = False
        feats.flags.writeable = False
        return Observation(spatial=spatial, features=feats)

    def goals_in_view(self) -> np.ndarray:
        """bool (H, W): the open goals the views show (the due ones when goals are staged)."""
        if self.config.staged_goals:
            p, h, w = self._pad, self.height, self.width
            return self._shown_flat.reshape(self._covered_pad.shape)[p : p + h, p : p + w]
        return ~self.covered

    def _positions(self) -> np.ndarray:
        """int64 (n, 2): (row, col) of every agent (rebuilt from the cells after a move)."""
        if not self._pos_ok:
            self._pos = self._cell_pos[self._cells]
            self._pos_ok = True
        return self._pos

    # ----------------------------------------------------------------------------- read-only state
    @property
    def positions(self) -> np.ndarray:
        """int64 (n, 2): (row, col) of every agent."""
        return _read_only(self._positions())

    @property
    def teams(self) -> np.ndarray:
        """int64 (n,): each agent's team."""
        return _read_only(self._teams)

    @property
    def committed(self) -> np.ndarray:
        """bool (n,): agents that have committed (terminal)."""
        return _read_only(self._committed)

    @property
    def goal_team(self) -> np.ndarray:
        """int64 (H, W): goal team per cell, -1 = none."""
        return _read_only(self._goal_team)

    @property
    def covered(self) -> np.ndarray:
        """bool (H, W): goals covered for good."""
        p = self._pad
        return _read_only(self._covered_pad[p : p + self.height, p : p + self.width])

    @property
    def obstacles(self) -> np.ndarray:
        """bool (H, W): obstacle cells."""
        return _read_only(self._obstacles)

    def blocked_for_good(self) -> np.ndarray:
        """bool (H, W): cells no agent will enter again (obstacles, committed agents)."""
        blocked = self._obstacles.copy()
        pos = self._positions()
        blocked[pos[self._committed, 0], pos[self._committed, 1]] = True
        return blocked

    def open_goals(self) -> np.ndarray:
        """bool (H, W): goals of any team not yet covered."""
        return (self._goal_team >= 0) & ~self.covered

    def completion(self) -> float:
        """Covered goals / all goals (all teams); 1.0 when there are no goals."""
        return self._n_covered / self._n_goals if self._n_goals else 1.0

    def team_completion(self) -> np.ndarray:
        """float64 (T,): covered / goals per team; 1.0 for a team without goals."""
        t = self.config.n_teams
        covered = np.bincount(self._goal_team[self.covered], minlength=t)
        total = self._team_goals
        return np.where(total > 0, covered / np.maximum(total, 1), 1.0)
