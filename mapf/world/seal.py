"""Commit order that never seals a goal off: may this cell be blocked for good right now?

Blocking a cell (an agent committing on it) splits the free space only if the cell is a cut
point. A cheap local test (are the free 4-neighbours joined through the 8-ring?) clears most
cells; the rest are checked globally: after the split, every region holding uncovered goals
must still hold at least as many uncommitted agents as goals.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

# The 8-ring around a cell in cyclic order; even entries are the 4-neighbours.
_RING = np.array([(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)])
_FOUR = np.array([(-1, 0), (0, 1), (1, 0), (0, -1)])


def _free_at(free: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """bool (m,): `free` at (row, col) `cells`, False outside the grid."""
    h, w = free.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w)
    out = np.zeros(len(cells), dtype=bool)
    out[inside] = free[cells[inside, 0], cells[inside, 1]]
    return out


def locally_simple(free: np.ndarray, cell: tuple[int, int]) -> bool:
    """True if blocking `cell` cannot disconnect its free 4-neighbours (they share one run of
    free cells in the 8-ring, so every path through the cell can go round it)."""
    ring = _free_at(free, np.asarray(cell) + _RING)
    if not ring[0::2].any():
        return True
    # Runs of consecutive free ring cells (cyclic); count the runs that hold a 4-neighbour.
    starts = ring & ~np.roll(ring, 1)
    if not starts.any():  # the whole ring is free: one run
        return True
    run_id = np.cumsum(starts) % int(starts.sum())  # a run wrapping past the end joins the first
    return np.unique(run_id[0::2][ring[0::2]]).size <= 1


def safe_to_block(
    free: np.ndarray, goals: np.ndarray, agents: np.ndarray, cell: tuple[int, int]
) -> bool:
    """May `cell` be blocked for good? `free`: passable cells now (not obstacle, not committed);
    `goals`: uncovered goals still to fill, `cell` excluded; `agents`: (row, col) of the
    uncommitted agents that will still move after this commit."""
    if locally_simple(free, cell):
        return True
    rest = free.copy()
    rest[cell] = False
    labels, count = ndimage.label(rest)
    if count <= 1:
        return True
    goal_count = np.bincount(labels[goals & rest], minlength=count + 1)
    agent_count = np.bincount(labels[agents[:, 0], agents[:, 1]], minlength=count + 1)
    # Only the regions the split creates can go short: those touching the cell.
    nbrs = np.asarray(cell) + _FOUR
    nbrs = nbrs[_free_at(rest, nbrs)]
    near = np.unique(labels[nbrs[:, 0], nbrs[:, 1]])
    return bool((agent_count[near] >= goal_count[near]).all())


def _exterior(goals: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Free non-goal cells of the regions touching the border (else the largest region)."""
    labels, count = ndimage.label(~goals & ~obstacles)
    if count == 0:
        return np.zeros_like(goals)
    rim = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    touching = np.unique(rim[rim > 0])
    if touching.size == 0:
        touching = np.array([1 + int(np.bincount(labels.ravel())[1:].argmax())])
    return np.isin(labels, touching)


def grid_distance(sources: np.ndarray, passable: np.ndarray) -> np.ndarray:
    """int64 (H, W): 4-connected steps from the nearest `sources` cell through `passable`
    cells; H·W + 1 where none reaches (one vectorised dilation per distance level)."""
    big = sources.size + 1
    frontier = sources.copy()
    dist = np.where(frontier, 0, big)
    level = 0
    while frontier.any():
        level += 1
        grow = np.zeros_like(frontier)
        grow[1:] |= frontier[:-1]
        grow[:-1] |= frontier[1:]
        grow[:, 1:] |= frontier[:, :-1]
        grow[:, :-1] |= frontier[:, 1:]
        frontier = grow & passable & (dist == big)
        dist[frontier] = level
    return dist


def commit_depth(goals: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """int64 (H, W): steps from the exterior, through any free cell (goals included).

    Filling deeper goals first is the order that never walls anyone out: the inner layer of
    a closed outline before its outer layer, the middle of a filled region before its rim.
    """
    return grid_distance(_exterior(goals, obstacles), ~obstacles)


def _shift(a: np.ndarray, dr: int, dc: int, fill: int | bool) -> np.ndarray:
    """a moved so that out[r, c] = a[r + dr, c + dc] (`fill` outside the grid)."""
    h, w = a.shape
    padded = np.pad(a, 1, constant_values=fill)
    return padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]


class FillOrder:
    """Which open goals may be filled now, from a static depth map (`commit_depth`).

    A cell's parents are its free neighbours one level shallower that are themselves reached
    from the exterior that way. A goal must wait while it is the only parent of a deeper cell
    with an open goal in its cone (the cells reached by steps one deeper each time): filling
    it would push those goals' way round. So a ring closes only once what it encloses is full,
    the rim of a filled region waits for its middle, and a line that runs inward fills in any
    order (each of its cells has a second parent beside it).
    """

    def __init__(self, depth: np.ndarray) -> None:
        self.depth = depth
        self.shape = depth.shape
        flat = depth.reshape(-1)
        reachable = flat <= flat.size
        self.top = int(flat[reachable].max(initial=0))
        self.level_cells = [np.flatnonzero(flat == level) for level in range(self.top + 1)]
        local = np.zeros(flat.size, dtype=np.int64)  # index of a cell within its level
        for cells in self.level_cells:
            local[cells] = np.arange(cells.size)
        # Every (child, parent) pair of neighbours one level apart, grouped by child level.
        idx = np.arange(flat.size).reshape(self.shape)
        child_list, parent_list = [], []
        for dr, dc in _FOUR:
            nb = _shift(idx, dr, dc, -1).reshape(-1)
            ok = (nb >= 0) & reachable & (flat[np.maximum(nb, 0)] == flat - 1)
            child_list.append(np.flatnonzero(ok))
            parent_list.append(nb[ok])
        child, parent = np.concatenate(child_list), np.concatenate(parent_list)
        order = np.argsort(flat[child], kind="stable")
        self.child, self.parent = child[order], parent[order]
        bounds = np.searchsorted(flat[self.child], np.arange(self.top + 2))
        self.pairs = [slice(int(bounds[level]), int(bounds[level + 1]))
                      for level in range(self.top + 1)]
        self.child_local, self.parent_local = local[self.child], local[self.parent]

    def committable(self, open_goals: np.ndarray, free: np.ndarray) -> np.ndarray:
        """`open_goals` whose turn has come, given the `free` cells (not blocked for good)."""
        free_f, open_f = free.reshape(-1), open_goals.reshape(-1)
        reached = np.zeros(free_f.size, dtype=bool)
        parents = np.zeros(free_f.size, dtype=np.int64)
        reached[self.level_cells[0]] = free_f[self.level_cells[0]]
        for level in range(1, self.top + 1):  # parents counted level by level, outward
            cells, pairs = self.level_cells[level], self.pairs[level]
            ok = reached[self.parent[pairs]]
            count = np.bincount(self.child_local[pairs][ok], minlength=cells.size)
            parents[cells] = count
            reached[cells] = free_f[cells] & (count > 0)
        behind = open_f & (self.depth.reshape(-1) <= self.top)
        for level in range(self.top - 1, -1, -1):  # open goals in the cone, inward to out
            cells, pairs = self.level_cells[level], self.pairs[level + 1]
            hit = behind[self.child[pairs]]
            up = np.bincount(self.parent_local[pairs][hit], minlength=cells.size) > 0
            behind[cells] |= free_f[cells] & up
        at_risk = behind & reached & (parents == 1)
        sole_parent = np.zeros_like(reached)
        sole_parent[self.parent[at_risk[self.child]]] = True
        return open_goals & ~(sole_parent & reached).reshape(self.shape)
