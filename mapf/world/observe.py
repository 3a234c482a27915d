"""Observation builder: per-team padded channel maps, sliding-window gather and goal counts."""

from __future__ import annotations

import numpy as np


def channel_tables(n_teams: int) -> tuple[np.ndarray, np.ndarray]:
    """(agent_ch, goal_ch), int64 (T, T): channel of team u's agents / goals as team t sees them."""
    t = np.arange(n_teams)[:, None]
    u = np.arange(n_teams)[None, :]
    rel = (u - t) % n_teams  # 0 = own team, then t+1, t+2, ... mod T
    agent_ch = np.where(rel == 0, 1, 2 + rel)
    goal_ch = np.where(rel == 0, 2, 2 + n_teams)  # every other team shares the last channel
    return agent_ch.astype(np.int64), goal_ch.astype(np.int64)


class ObsBuilder:
    """Keeps one padded code map per viewing team and cuts V x V windows from it.

    Cell codes are bit masks whose bit c is channel c in the viewing team's own channel order, so
    an agent's frame is one window of its team's map (V row copies) expanded bit by bit; the maps
    are updated in place for the few cells that change per step. `cnt[t, pr, pc]` = team t's
    uncovered goals in the window centred on padded cell (pr, pc), updated as goals get covered
    rather than recounted per agent.
    """

    def __init__(
        self,
        k: int,
        pad: int,
        n_teams: int,
        walls: np.ndarray,
        goal_team: np.ndarray,
    ) -> None:
        # walls: bool (Hp, Wp), padded (border and obstacles); goal_team: int64 (Hp, Wp), -1 none.
        if pad < k:
            raise ValueError(f"pad {pad} < view radius {k}")
        self.k = k
        self.n_teams = n_teams
        self.n_channels = 3 if n_teams == 1 else 3 + n_teams
        self.side = 2 * k + 1
        self.agent_ch, self.goal_ch = channel_tables(n_teams)
        dtype = np.dtype(np.uint8 if self.n_channels <= 8 else np.uint32)
        self.bits = [dtype.type(1 << c) for c in range(self.n_channels)]
        hp, wp = walls.shape
        self.hp, self.wp = hp, wp
        self.code = np.zeros((n_teams, hp * wp), dtype=dtype)
        self.code[:, walls.reshape(-1)] = 1
        gflat = goal_team.reshape(-1)
        cells = np.flatnonzero(gflat >= 0)
        self.code[:, cells] |= (1 << self.goal_ch[:, gflat[cells]]).astype(dtype)
        # `rows[p]` = the V window rows starting at flat cell p, each one opaque V-cell element:
        # a gather then copies n*V short runs instead of n*V*V single cells.
        side, isz = self.side, dtype.itemsize
        self._rows = np.ndarray(
            shape=(self.code.size - (side - 1) * (wp + 1), side),
            dtype=np.dtype((np.void, side * isz)),
            buffer=self.code,
            strides=(isz, wp * isz),
        )
        self._corner = k * (wp + 1)  # flat offset from a window's centre to its top-left cell
        self._tmp = np.empty(0, dtype=dtype)
        self.cnt = self._goal_counts(goal_team)
        self._cnt_flat = self.cnt.reshape(-1)
        rows, cols = np.divmod(np.arange(side * side), side)
        self._box = rows * wp + cols  # flat offsets of a V x V block from its top-left cell

    def _goal_counts(self, goal_team: np.ndarray) -> np.ndarray:
        hp, wp, k = self.hp, self.wp, self.k
        own = goal_team[None, :, :] == np.arange(self.n_teams)[:, None, None]
        integral = np.zeros((self.n_teams, hp + 1, wp + 1), dtype=np.int32)
        np.cumsum(np.cumsum(own, axis=1, dtype=np.int32), axis=2, out=integral[:, 1:, 1:])
        lo_r = np.clip(np.arange(hp) - k, 0, hp)
        hi_r = np.clip(np.arange(hp) + k + 1, 0, hp)
        lo_c = np.clip(np.arange(wp) - k, 0, wp)
        hi_c = np.clip(np.arange(wp) + k + 1, 0, wp)

        def at(r: np.ndarray, c: np.ndarray) -> np.ndarray:
            return integral[:, r[:, None], c[None, :]]

        return at(hi_r, hi_c) - at(lo_r, hi_c) - at(hi_r, lo_c) + at(lo_r, lo_c)

    def _set(self, cells: np.ndarray, ch: np.ndarray, on: bool) -> None:
        # ch: (T, m) channel per view; cells are distinct, so read-modify-write is safe.
        views = np.arange(self.n_teams)[:, None]
        mask = (1 << ch).astype(self.code.dtype)
        cur = self.code[views, cells[None, :]]
        self.code[views, cells[None, :]] = (cur | mask) if on else (cur & ~mask)

    def place_agents(self, cells: np.ndarray, teams: np.ndarray) -> None:
        """Mark agents of `teams` on padded flat `cells` (at reset)."""
        self._set(cells, self.agent_ch[:, teams], True)

    def move_agents(self, old: np.ndarray, new: np.ndarray, teams: np.ndarray) -> None:
        """Agents of `teams` moved from padded flat cells `old` to `new` (each set distinct)."""
        ch = self.agent_ch[:, teams]
        # Clear before setting: a new cell may be another mover's old cell.
        self._set(old, ch, False)
        self._set(new, ch, True)

    def cover_goals(self, cells: np.ndarray, teams: np.ndarray) -> None:
        """Goals of `teams` on padded flat `cells` are now covered: hide them, update counts."""
        self._set(cells, self.goal_ch[:, teams], False)
        # The goal leaves every window that contains it: a V x V block of centres around it.
        idx = (teams * (self.hp * self.wp) + cells - self._corner)[:, None] + self._box[None, :]
        np.subtract.at(self._cnt_flat, idx.reshape(-1), 1)

    def mark_walls(self, cells: np.ndarray) -> None:
        """Padded flat `cells` are obstacles for good from now on, in every team's view."""
        self.code[:, cells] |= self.bits[0]

    def frames(self, cells: np.ndarray, teams: np.ndarray) -> np.ndarray:
        """bool (n, C, V, V): each agent's current view (centred on padded flat `cells`)."""
        n, side = cells.size, self.side
        starts = teams * (self.hp * self.wp) + cells - self._corner
        codes = self._rows[starts].view(self.code.dtype).reshape(n, side * side)
        if self._tmp.shape != codes.shape:
            self._tmp = np.empty_like(codes)
        out = np.empty((n, self.n_channels, side * side), dtype=bool)
        for c, bit in enumerate(self.bits):  # a loop over channels, vectorised over agents
            np.bitwise_and(codes, bit, out=self._tmp)
            np.not_equal(self._tmp, 0, out=out[:, c])
        return out.reshape(n, self.n_channels, side, side)

    def goals_in_view(self, cells: np.ndarray, teams: np.ndarray) -> np.ndarray:
        """int32 (n,): own-team uncovered goals in the view centred on padded flat `cells`."""
        return self._cnt_flat[teams * (self.hp * self.wp) + cells]
