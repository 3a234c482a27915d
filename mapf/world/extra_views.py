"""The features beyond the paper's nine: the far, depth and pending views, and the route view.

Each is built from tables (summed areas, distance fields) that change only when an agent
commits, so they are rebuilt only then; per step only the agents' gathers are paid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mapf.world.config import N_FEATURES, WorldConfig, n_features
from mapf.world.farview import (
    depth_features,
    depth_view,
    far_features,
    far_view,
    pending_view,
    summed_area,
)
from mapf.world.route import ROUTE_FEATURES, route_view
from mapf.world.seal import grid_distance


@dataclass
class WorldView:
    """What the extra views read of the world at one step (arrays owned by the world)."""

    goal_team: np.ndarray  # int64 (H, W), -1 = no goal
    # The maps only a rebuild of the tables reads (after a commit), built only then:
    open_goals: Callable[[], np.ndarray]  # bool (H, W): uncovered goals of any team
    seen: Callable[[], np.ndarray]  # bool (H, W): open goals the views show (due, if staged)
    blocked: Callable[[], np.ndarray]  # bool (H, W): obstacles and committed agents
    positions: np.ndarray  # int64 (n, 2)
    teams: np.ndarray  # int64 (n,)
    committed: np.ndarray  # bool (n,)
    n_covered: int  # goals covered so far: the tables' key


class ExtraViews:
    """Per episode: the cached tables of each extra view, and the features they give."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        self.width = n_features(config) - N_FEATURES
        self.depth = np.zeros((0, 0), dtype=np.int64)
        self._tables_at = -1
        self._goals: list[np.ndarray] = []  # per team: summed-area table of open goals in view
        self._depths: list[np.ndarray] = []  # per team: the same of those goals' depths
        self._pending: list[np.ndarray] = []  # per team: the same of open goals not yet due
        self._routes: list[np.ndarray] = []  # per team: distance along free cells to one

    def reset(self, depth: np.ndarray) -> None:
        """A new episode: `depth` is the pattern's commit depth (the depth view's)."""
        self.depth = depth
        self._tables_at = -1

    def features(self, view: WorldView) -> np.ndarray:
        """float32 (n, width): far view, depth view, pending view, route view, each if on."""
        cfg = self.config
        if self._tables_at != view.n_covered:  # goals and fixed agents change only on a commit
            self._build(view)
        out = np.empty((view.teams.size, self.width), np.float32)
        scales = cfg.far_scales
        far, depth = far_features(len(scales)), depth_features(len(scales))
        for team in range(cfg.n_teams):  # a loop over teams, vectorised over agents
            members = view.teams == team
            if not members.any():
                continue
            rows, cols = view.positions[members, 0], view.positions[members, 1]
            at = 0
            if scales:
                free = np.zeros(view.goal_team.shape, dtype=bool)
                movers = members & ~view.committed
                free[view.positions[movers, 0], view.positions[movers, 1]] = True
                out[members, :far] = far_view(scales, self._goals[team], summed_area(free),
                                              rows, cols)
                at = far
            if cfg.far_depth:
                out[members, at:at + depth] = depth_view(scales, self._goals[team],
                                                         self._depths[team], rows, cols,
                                                         self.depth[rows, cols])
                at += depth
            if cfg.far_pending:
                out[members, at:at + 9 * len(scales)] = pending_view(scales, self._pending[team],
                                                                     rows, cols)
                at += 9 * len(scales)
            if cfg.route_view:
                out[members, at:at + ROUTE_FEATURES] = route_view(self._routes[team], rows, cols)
        return out

    def _build(self, view: WorldView) -> None:
        cfg = self.config
        teams = range(cfg.n_teams)
        own = [view.goal_team == team for team in teams]
        seen = view.seen()
        if cfg.far_scales:
            shown = [g & seen for g in own]
            self._goals = [summed_area(g) for g in shown]
            if cfg.far_depth:
                self._depths = [summed_area(np.where(g, self.depth, 0)) for g in shown]
            if cfg.far_pending:
                hidden = view.open_goals() & ~seen
                self._pending = [summed_area(g & hidden) for g in own]
        if cfg.route_view:
            free = ~view.blocked()
            self._routes = [grid_distance(g & seen & free, free) for g in own]
        self._tables_at = view.n_covered
