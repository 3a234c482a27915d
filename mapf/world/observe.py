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


# Window rows up to this many cells are copied as one 16-byte element each (numpy's fast
# gather path); wider views fall back to an opaque V-byte element (a memmove per row).
_WIDE = 16
_SLACK = _WIDE  # bytes after a frame buffer that the last 16-byte row store may run into


def frame_buffer(n: int, n_channels: int, side: int) -> np.ndarray:
    """bool (n, 2, C, V·V) for an observation, with `_SLACK` writable bytes after its end."""
    size = n * 2 * n_channels * side * side
    return np.empty(size + _SLACK, dtype=np.uint8)[:size].view(bool).reshape(
        n, 2, n_channels, side * side)


class ObsBuilder:
    """Keeps one padded bool plane per channel and viewing team, and cuts V x V windows.

    `planes[t, c]` is channel c in viewing team t's own channel order, so an agent's frame is
    C windows of its team's planes, V row copies each; the planes are updated in place for the
    few cells that change per step. A row of V ≤ 16 cells is read as one 16-byte element (4×
    faster to gather than a V-byte one) and stored at a pitch of V bytes, each store
    overrunning into the next row, which is stored after it: `frames` writes into
    `frame_buffer` arrays only.
    `cnt[t, pr, pc]` = team t's uncovered goals in the window centred on padded cell (pr, pc),
    updated as goals get covered rather than recounted per agent.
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
        self.side = side = 2 * k + 1
        self.agent_ch, self.goal_ch = channel_tables(n_teams)
        hp, wp = walls.shape
        self.hp, self.wp = hp, wp
        cells = hp * wp
        # Each plane is followed by _WIDE spare cells so a 16-byte row read stays inside.
        self._store = np.zeros((n_teams, self.n_channels, cells + _WIDE), dtype=bool)
        self.planes = self._store[:, :, :cells]
        self.planes[:, 0] = walls.reshape(-1)
        gflat = goal_team.reshape(-1)
        at = np.flatnonzero(gflat >= 0)
        views = np.arange(n_teams)[:, None]
        self.planes[views, self.goal_ch[:, gflat[at]], at[None, :]] = True
        wide = side <= _WIDE
        item = np.dtype(np.complex128) if wide else np.dtype((np.void, side))
        st = self._store.strides
        # `_rows[t, c, p]` = the V window rows starting at flat cell p of plane (t, c).
        self._rows = np.ndarray(
            shape=(n_teams, self.n_channels, cells - (side - 1) * (wp + 1), side),
            dtype=item, buffer=self._store, strides=(st[0], st[1], 1, wp),
        )
        self._wide = wide
        self._chan = np.arange(self.n_channels)[None, :]
        self._corner = k * (wp + 1)  # flat offset from a window's centre to its top-left cell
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

    def _set(self, cells: np.ndarray, teams: np.ndarray, table: np.ndarray, on: bool) -> None:
        """Set (or clear) on padded flat `cells` the channel `table[view, team]` of each
        item's team, in every view."""
        if self.n_teams == 1:  # one view, one channel: a plain scatter
            self.planes[0, int(table[0, 0]), cells] = on
            return
        views = np.arange(self.n_teams)[:, None]
        self.planes[views, table[:, teams], cells[None, :]] = on

    def place_agents(self, cells: np.ndarray, teams: np.ndarray) -> None:
        """Mark agents of `teams` on padded flat `cells` (at reset)."""
        self._set(cells, teams, self.agent_ch, True)

    def move_agents(self, old: np.ndarray, new: np.ndarray, teams: np.ndarray) -> None:
        """Agents of `teams` moved from padded flat cells `old` to `new` (each set distinct)."""
        # Clear before setting: a new cell may be another mover's old cell.
        self._set(old, teams, self.agent_ch, False)
        self._set(new, teams, self.agent_ch, True)

    def hide_goals(self, cells: np.ndarray, teams: np.ndarray) -> None:
        """Goals of `teams` on padded flat `cells` leave the views (covered, or not yet due
        when goals are staged): clear their bits, update the counts."""
        self._set(cells, teams, self.goal_ch, False)
        self._count(cells, teams, -1)

    def show_goals(self, cells: np.ndarray, teams: np.ndarray) -> None:
        """Hidden goals of `teams` on padded flat `cells` show again (staged goals)."""
        self._set(cells, teams, self.goal_ch, True)
        self._count(cells, teams, 1)

    def _count(self, cells: np.ndarray, teams: np.ndarray, sign: int) -> None:
        """Add `sign` to the goal count of every window that holds one of `cells`: a V x V
        block of centres around each."""
        if cells.size == 0:
            return
        idx = ((teams * (self.hp * self.wp) + cells - self._corner)[:, None]
               + self._box[None, :]).reshape(-1)
        if cells.size == 1:  # one box: its indices are distinct
            self._cnt_flat[idx] += sign
            return
        # Boxes may overlap: count each centre's hits over their span (ufunc.at cost 5× more).
        lo = int(idx.min())
        hits = np.bincount(idx - lo)
        self._cnt_flat[lo:lo + hits.size] += sign * hits.astype(self._cnt_flat.dtype)

    def mark_walls(self, cells: np.ndarray) -> None:
        """Padded flat `cells` are obstacles for good from now on, in every team's view."""
        self.planes[:, 0, cells] = True

    def frames(self, cells: np.ndarray, teams: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Each agent's current view (centred on padded flat `cells`) into `out`, bool
        (n, C, V·V): the frame-t half of a `frame_buffer` array. Views of V ≤ 16 overrun each
        agent's frame by up to 15 bytes, into the next agent's frame t-1 (write that after)
        or the buffer's slack."""
        n, side, c = cells.size, self.side, self.n_channels
        starts = cells - self._corner
        if self.n_teams == 1:  # one index array gathers faster than three broadcast ones
            rows = self._rows[0][:, starts].transpose(1, 0, 2)  # (n, C, V) elements
        else:
            rows = self._rows[teams[:, None], self._chan, starts[:, None]]
        if not self._wide:
            out.reshape(n, c, side, side).view(rows.dtype).reshape(n, c, side)[...] = rows
            return out
        if out.strides[-1] != 1 or out.strides[-2] != side * side:
            raise ValueError("frames writes into a frame_buffer's frame-t half only")
        root, offset = _root(out)
        dst = np.ndarray(shape=(n, c, side), dtype=rows.dtype, buffer=root, offset=offset,
                         strides=(out.strides[0], side * side, side))
        # numpy stores in increasing address order (dst's strides are all positive and
        # descending), so every row's overrun is overwritten by a row stored after it.
        dst[...] = rows
        return out

    def goals_in_view(self, cells: np.ndarray, teams: np.ndarray) -> np.ndarray:
        """int32 (n,): own-team uncovered goals in the view centred on padded flat `cells`."""
        return self._cnt_flat[teams * (self.hp * self.wp) + cells]


def _root(view: np.ndarray) -> tuple[np.ndarray, int]:
    """The array owning `view`'s memory, and the byte offset of `view`'s first element in it."""
    root = view
    while root.base is not None:
        root = root.base
    start = view.__array_interface__["data"][0] - root.__array_interface__["data"][0]
    return root, int(start)
