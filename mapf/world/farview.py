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
    """Raise ValueError unless every scale is an odd block side ≥ 1 (the agent's cell is a centre)."""
    for s in scales:
        if s < 1 or s % 2 == 0:
            raise ValueError(f"far-view scales must be odd block sides >= 1, got {scales}")


def _integral(layers: np.ndarray) -> np.ndarray:
    """int32 (L, H+1, W+1) summed-area tables with a zero first row and column."""
    n_layers, h, w = layers.shape
    out = np.zeros((n_layers, h + 1, w + 1), dtype=np.int32)
    np.cumsum(np.cumsum(layers, axis=1, dtype=np.int32), axis=2, out=out[:, 1:, 1:])
    return out


def _block_bounds(centre: np.ndarray, s: int, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), int64 (n, 3): clipped half-open ranges of the 3 blocks of side s per axis."""
    mid = centre[:, None] + _OFFSETS[None, :] * s
    lo = np.clip(mid - s // 2, 0, limit)
    hi = np.clip(mid + s // 2 + 1, 0, limit)
    return lo, hi


def block_sums(tables: np.ndarray, rows: np.ndarray, cols: np.ndarray, s: int) -> np.ndarray:
    """int (L, n, 3, 3): sums of each summed-area table over each agent's 3×3 blocks of side s."""
    n_layers, h1, w1 = tables.shape
    r0, r1 = _block_bounds(rows, s, h1 - 1)
    c0, c1 = _block_bounds(cols, s, w1 - 1)
    # Flat gathers (2-D fancy indexing is slower), the indices shared by every layer.
    layer = (np.arange(n_layers) * (h1 * w1))[:, None, None, None]
    flat = tables.reshape(-1)

    def at(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        return flat.take(layer + ((r * w1)[:, :, None] + c[:, None, :])[None])

    return at(r1, c1) - at(r0, c1) - at(r1, c0) + at(r0, c0)


def far_view(
    scales: tuple[int, ...],
    open_goals: np.ndarray,
    free_agents: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
) -> np.ndarray:
    """float32 (n, far_features(len(scales))): per scale, 9 goal then 9 agent densities (√).

    `open_goals`, `free_agents`: (H, W) 0/1 maps of the viewer's team; `rows`, `cols`: (n,)."""
    n = rows.size
    out = np.empty((n, far_features(len(scales))), dtype=np.float32)
    if not scales:
        return out
    tables = _integral(np.stack([open_goals, free_agents]))
    for i, s in enumerate(scales):  # a loop over scales (one or two), vectorised over agents
        sums = block_sums(tables, rows, cols, s).reshape(2, n, 9)
        out[:, i * PER_SCALE:(i + 1) * PER_SCALE] = np.sqrt(
            sums.transpose(1, 0, 2).reshape(n, PER_SCALE) / float(s * s))
    return out
