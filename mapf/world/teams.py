"""Splitting one pattern among teams: each team gets a contiguous part of it."""

from __future__ import annotations

import numpy as np


def split_among_teams(goals: np.ndarray, n_teams: int, angle: float) -> np.ndarray:
    """int64 (H, W) goal teams, -1 elsewhere: the goal cells of the bool mask `goals` ordered
    along the direction `angle` (radians) and cut into `n_teams` runs of equal size (the
    first teams get one more when it does not divide), so that each team forms one part of
    the shape, as the paper's teams share the plane."""
    if n_teams < 1:
        raise ValueError(f"n_teams must be >= 1, got {n_teams}")
    out = np.full(goals.shape, -1, dtype=np.int64)
    rows, cols = np.nonzero(goals)
    if n_teams == 1:
        out[rows, cols] = 0
        return out
    along = rows * np.sin(angle) + cols * np.cos(angle)
    order = np.lexsort((cols, rows, along))  # ties by position: the split is deterministic
    team = np.empty(rows.size, dtype=np.int64)
    team[order] = np.arange(rows.size) * n_teams // max(rows.size, 1)
    out[rows, cols] = team
    return out


def team_counts(goal_team: np.ndarray, n_teams: int, agents: int | None) -> tuple[int, ...]:
    """Bodies per team: one per goal of the team, or `agents` shared in proportion to the
    teams' goals (largest remainders first, at least one a team)."""
    goals = np.bincount(goal_team[goal_team >= 0], minlength=n_teams)
    if agents is None:
        return tuple(int(g) for g in goals)
    share = goals / max(int(goals.sum()), 1) * agents
    counts = np.floor(share).astype(np.int64)
    rest = agents - int(counts.sum())
    counts[np.argsort(counts - share, kind="stable")[:rest]] += 1
    return tuple(int(c) for c in np.maximum(counts, 1))
