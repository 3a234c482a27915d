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
