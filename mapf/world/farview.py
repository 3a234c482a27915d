"""The far view: coarse counts of open goals and free agents in 3×3 blocks around each agent.

The paper's view is a (2k+1)² window; at 150×150 most agents start with nothing in it and
must search blind. The far view adds, per scale s, the 3×3 blocks of side s centred on the
agent (the middle block holds the agent): in each, the density of the team's uncovered goals
and of its uncommitted agents, as a square root (densities of 2–6 % stay distinguishable
from 0 and a full block reads 1). Densities, not counts, so a net trained on 16–48 grids
reads a 150×150 grid the same way. Cells outside the grid count as empty.
"""

from __future__ import annotations

import numpy as np

_OFFSETS = np.array([-1, 0, 1], dtype=np.int64)
PER_SCALE = 2 * 9  # (goals, agents) × 3 × 3 blocks


def far_features(n_scales: int) -> int:
    """Features the far view adds for `n_scales` scales."""
    return PER_SCALE * n_scales


def check_scales(scales: tuple[int, ...]) -> None:
    """Raise ValueError unless every scale is an odd block side ≥ 1 (blocks centre on a cell)."""
    for s in scales:
        if s < 1 or s % 2 == 0:
            raise ValueError(f"far-view scales must be odd block sides >= 1, got {scales}")


def summed_area(mask: np.ndarray) -> np.ndarray:
    """int32 (H+1, W+1) summed-area table of a 0/1 map, with a zero first row and column."""
    h, w = mask.shape
    out = np.zeros((h + 1, w + 1), dtype=np.int32)
    np.cumsum(np.cumsum(mask, axis=0, dtype=np.int32), axis=1, out=out[1:, 1:])
    return out


def _block_bounds(centre: np.ndarray, s: int, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), int64 (n, 3): clipped half-open ranges of the 3 blocks of side s per axis."""
    mid = centre[:, None] + _OFFSETS[None, :] * s
    lo = np.clip(mid - s // 2, 0, limit)
    hi = np.clip(mid + s // 2 + 1, 0, limit)
    return lo, hi


def _corners(shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray, s: int) -> np.ndarray:
    """int64 (4, n, 3, 3): flat indices into a summed-area table of the corners of each
    agent's 3×3 blocks of side s, in the order (+, −, −, +) of the block-sum formula."""
    h1, w1 = shape
    r0, r1 = _block_bounds(rows, s, h1 - 1)
    c0, c1 = _block_bounds(cols, s, w1 - 1)
    r0, r1 = (r0 * w1)[:, :, None], (r1 * w1)[:, :, None]
    c0, c1 = c0[:, None, :], c1[:, None, :]
    return np.stack([r1 + c1, r0 + c1, r1 + c0, r0 + c0])


def block_sums(table: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """int (n, 3, 3): sums of a summed-area `table` over the blocks `corners` (`_corners`)."""
    v = table.reshape(-1).take(corners)  # flat gathers: 2-D fancy indexing is slower
    return v[0] - v[1] - v[2] + v[3]


def far_view(
    scales: tuple[int, ...],
    goal_table: np.ndarray,
    agent_table: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
) -> np.ndarray:
    """float32 (n, far_features(len(scales))): per scale, 9 goal then 9 agent densities (√).

    `goal_table`, `agent_table`: `summed_area` of the viewer team's open goals and
    uncommitted agents; `rows`, `cols`: (n,) the viewers' cells."""
    n = rows.size
    out = np.empty((n, far_features(len(scales))), dtype=np.float32)
    for i, s in enumerate(scales):  # a loop over scales (one or two), vectorised over agents
        corners = _corners(goal_table.shape, rows, cols, s)
        base = i * PER_SCALE
        out[:, base:base + 9] = _densities(goal_table, corners, s)
        out[:, base + 9:base + PER_SCALE] = _densities(agent_table, corners, s)
    return out


def _densities(table: np.ndarray, corners: np.ndarray, s: int) -> np.ndarray:
    """float (n, 9): √ of the share of each block of side s that `table` counts."""
    return np.sqrt(block_sums(table, corners).reshape(corners.shape[1], 9) / float(s * s))


def pending_features(n_scales: int) -> int:
    """Features the pending view adds for `n_scales` scales: one per block."""
    return 9 * n_scales


def pending_view(
    scales: tuple[int, ...], pending_table: np.ndarray, rows: np.ndarray, cols: np.ndarray
) -> np.ndarray:
    """float32 (n, pending_features(len(scales))): per scale and block, the density (√) of the
    viewer team's open goals that are not yet due (staged goals hide them from every other
    view), so an agent with nothing due near it still sees where the pattern's rest lies.

    `pending_table`: `summed_area` of those goals; `rows`, `cols`: (n,) the viewers' cells."""
    out = np.empty((rows.size, pending_features(len(scales))), dtype=np.float32)
    for i, s in enumerate(scales):
        out[:, 9 * i:9 * i + 9] = _densities(pending_table, _corners(pending_table.shape, rows,
                                                                     cols, s), s)
    return out


DEPTH_SCALE = 4.0  # cells of commit depth over which the depth feature saturates (tanh)


def depth_features(n_scales: int) -> int:
    """Features the depth view adds for `n_scales` scales: one per block."""
    return 9 * n_scales


def depth_view(
    scales: tuple[int, ...],
    goal_table: np.ndarray,
    depth_table: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    own_depth: np.ndarray,
) -> np.ndarray:
    """float32 (n, depth_features(len(scales))): per scale and block, how much deeper than the
    viewer's cell the block's open goals lie on average (tanh of the difference over
    DEPTH_SCALE; 0 for a block without one). Depth is the pattern's static commit depth, the
    steps in from the free space outside it: the goals inside an outline read deeper than
    the outline, so an agent on a ring can tell that it encloses open goals.

    `goal_table`, `depth_table`: `summed_area` of the viewer team's open goals and of those
    goals' depths; `own_depth`: (n,) the depth of each viewer's cell."""
    n = rows.size
    out = np.empty((n, depth_features(len(scales))), dtype=np.float32)
    for i, s in enumerate(scales):
        corners = _corners(goal_table.shape, rows, cols, s)
        count = block_sums(goal_table, corners).reshape(n, 9)
        total = block_sums(depth_table, corners).reshape(n, 9)
        mean = total / np.maximum(count, 1)
        diff = np.where(count > 0, mean - own_depth[:, None], 0.0)
        out[:, 9 * i:9 * i + 9] = np.tanh(diff / DEPTH_SCALE)
    return out
