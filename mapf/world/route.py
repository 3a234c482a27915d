"""The route view: which of an agent's moves shortens its way, along free cells, to a goal.

The far view tells an agent where open goals lie as the crow flies; inside a shape whose
strokes are already filled (the mandala's rings and petals) the way in winds through the
gaps, and the straight line leads to a wall. The route view is a distance field over the
cells no agent is fixed on, from the team's open goals in view (the due ones when goals are
staged): per move, whether it steps closer, and whether any is reachable at all.

Not how far: a 150×150 test puts agents farther from every goal than any 16–48 training grid
does, and a distance feature read there is out of the training range (measured: a
tanh(distance / 16) feature saturated at test scale, and the team, trained 30 minutes, stood
still far from the goals as if none could be reached; docs/learning.md).
"""

from __future__ import annotations

import numpy as np

ROUTE_FEATURES = 5  # closer by UP, DOWN, LEFT, RIGHT; then 1 if a goal can be reached
_MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # UP, DOWN, LEFT, RIGHT, as ACTION_DELTAS[1:]


def route_view(dist: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """float32 (n, ROUTE_FEATURES) from `dist` (`seal.grid_distance` of the goals, H·W + 1
    where none is reachable) at the agents' cells `rows`, `cols`: 1 per move whose cell is
    nearer a goal, then 1 where a goal can be reached (0 where none can)."""
    unreachable = dist.size + 1
    padded = np.pad(dist, 1, constant_values=unreachable)
    r, c = rows + 1, cols + 1
    own = padded[r, c]
    out = np.empty((rows.size, ROUTE_FEATURES), dtype=np.float32)
    for i, (dr, dc) in enumerate(_MOVES):
        out[:, i] = padded[r + dr, c + dc] < own
    out[:, 4] = own < unreachable
    return out
