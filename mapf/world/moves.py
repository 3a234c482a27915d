"""Episode layout checks, agent placement, and simultaneous-move resolution on a flat grid."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def parse_layout(
    goals: np.ndarray,
    n_agents: int | Sequence[int] | None,
    obstacles: np.ndarray | None,
    n_teams: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(goal_team int64 (H, W), obstacles bool (H, W), agents per team int64 (T,)); ValueError
    on an inconsistent layout. A bool goal mask is team 0; an int `n_agents` is every team's."""
    goals = np.asarray(goals)
    if goals.ndim != 2 or goals.shape[0] < 1 or goals.shape[1] < 1:
        raise ValueError(f"goals must be a non-empty (H, W) array, got shape {goals.shape}")
    if goals.dtype == np.bool_:
        goal_team = np.where(goals, 0, -1).astype(np.int64)
    elif np.issubdtype(goals.dtype, np.integer):
        goal_team = goals.astype(np.int64)
        if goal_team.min() < -1 or goal_team.max() >= n_teams:
            raise ValueError(f"goal teams must lie in [-1, {n_teams}), got {goals.min()}..")
    else:
        raise ValueError(f"goals must be bool or int, got {goals.dtype}")
    blocked = np.zeros(goal_team.shape, dtype=bool)
    if obstacles is not None:
        blocked = np.asarray(obstacles, dtype=bool)
        if blocked.shape != goal_team.shape:
            raise ValueError(f"obstacles shape {blocked.shape} != goals shape {goal_team.shape}")
        if (blocked & (goal_team >= 0)).any():
            raise ValueError("a goal lies on an obstacle")
    if n_agents is None:
        counts = np.bincount(goal_team[goal_team >= 0], minlength=n_teams)
    elif isinstance(n_agents, int | np.integer):
        counts = np.full(n_teams, int(n_agents))
    else:
        counts = np.asarray(n_agents, dtype=np.int64)
        if counts.shape != (n_teams,):
            raise ValueError(f"n_agents needs one count per team ({n_teams}), got {n_agents}")
    if (counts < 0).any():
        raise ValueError(f"negative agent count: {counts}")
    return goal_team, blocked, counts.astype(np.int64)


def place_agents(
    blocked: np.ndarray, n: int, positions: np.ndarray | None, rng: np.random.Generator
) -> np.ndarray:
    """int64 (n,): flat (unpadded) start cells, distinct and free; random unless `positions`."""
    h, w = blocked.shape
    if positions is None:
        free = np.flatnonzero(~blocked.reshape(-1))
        if n > free.size:
            raise ValueError(f"{n} agents do not fit on {free.size} free cells")
        return rng.choice(free, size=n, replace=False).astype(np.int64)
    pos = np.asarray(positions, dtype=np.int64).reshape(-1, 2)
    if pos.shape[0] != n:
        raise ValueError(f"positions has {pos.shape[0]} rows for {n} agents")
    if not ((pos >= 0).all() and (pos[:, 0] < h).all() and (pos[:, 1] < w).all()):
        raise ValueError("a position lies outside the grid")
    start = pos[:, 0] * w + pos[:, 1]
    if np.unique(start).size != n or blocked.reshape(-1)[start].any():
        raise ValueError("positions must be distinct free cells")
    return start


def resolve_moves(
    cells: np.ndarray,
    targets: np.ndarray,
    occupancy: np.ndarray,
    claim: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """bool (n,): which agents move from `cells` to `targets` (both flat indices, int64).

    `targets[i] == cells[i]` means agent i stays (by choice, committed, or walled). `occupancy`
    maps a flat cell to the agent on it (-1 = empty); `claim` is a scratch array of the same size
    whose contents are ignored and overwritten. The result is collision-free: a contested cell goes
    to one contender chosen by `rng`, two agents never swap, and an agent whose target is held by
    an agent that ends up staying stays too; rotating cycles of three or more all move.
    """
    moving = targets != cells
    movers = np.flatnonzero(moving)
    if movers.size == 0:
        return moving
    goal = targets[movers]

    # Contest: every mover writes its id into its target cell; the one that survives wins. Only
    # when a cell got several writers is the write order shuffled, so the winner is uniform.
    claim[goal] = movers
    won = claim[goal] == movers
    if not won.all():
        order = rng.permutation(movers.size)
        claim[goal[order]] = movers[order]
        won = claim[goal] == movers
        moving[movers[~won]] = False
        movers = movers[won]
        goal = goal[won]

    # Movers heading for an occupied cell depend on the occupant; the rest move for sure.
    occupant = occupancy[goal]
    held = occupant >= 0
    movers = movers[held]
    occupant = occupant[held]
    if movers.size == 0:
        return moving

    # Swap: the occupant wants my cell while I want its cell; both stay.
    swap = moving[occupant] & (targets[occupant] == cells[movers])
    if swap.any():
        moving[movers[swap]] = False
        keep = ~swap
        movers = movers[keep]
        occupant = occupant[keep]

    # Blocked chains: stop every mover whose occupant stays, until nothing changes. Each round is
    # vectorised; the round count is bounded by the longest chain of followers.
    while movers.size:
        stuck = ~moving[occupant]
        if not stuck.any():
            break
        moving[movers[stuck]] = False
        free = ~stuck
        movers = movers[free]
        occupant = occupant[free]
    return moving
