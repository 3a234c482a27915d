"""Render world frames to images, save GIF/PNG, and plot completion curves."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from PIL import Image

BACKGROUND = (255, 255, 255)
OBSTACLE = (40, 40, 40)
# tab10 without its grey, which would be confused with obstacles.
_BASE = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207),
], dtype=np.float64)
_TARGET_PX = 600  # the longer image side stays at or under this (and above 300 up to 600 cells)


class TeamColours(NamedTuple):
    """RGB colours used for one team."""

    agent: tuple[int, int, int]      # moving agent
    committed: tuple[int, int, int]  # agent that has committed on a goal
    goal: tuple[int, int, int]       # uncovered goal
    covered: tuple[int, int, int]    # covered goal whose agent is not drawn on it


def _rgb(v: np.ndarray) -> tuple[int, int, int]:
    r, g, b = (int(x) for x in np.rint(v))
    return r, g, b


def team_colours(team: int) -> TeamColours:
    """Colours of a team; teams beyond the palette reuse it cyclically."""
    base = _BASE[team % len(_BASE)]
    white = np.array(BACKGROUND, dtype=np.float64)
    return TeamColours(
        agent=_rgb(base),
        committed=_rgb(base * 0.55),  # darker: it is settled
        goal=_rgb(white + (base - white) * 0.3),  # pale tint: still to be reached
        covered=_rgb(white + (base - white) * 0.6),
    )


def default_cell_px(height: int, width: int) -> int:
    """Pixels per cell so the longer side is at most ~600 px (and at least 1 px per cell)."""
    return max(1, _TARGET_PX // max(height, width))


def _table(n_teams: int, field: str) -> np.ndarray:
    return np.array([getattr(team_colours(t), field) for t in range(n_teams)], dtype=np.uint8)


def render_frame(
    goal_team: np.ndarray,
    covered: np.ndarray,
    positions: np.ndarray,
    teams: np.ndarray,
    committed: np.ndarray,
    obstacles: np.ndarray | None = None,
    cell_px: int | None = None,
) -> Image.Image:
    """RGB image of one world state: goals as full cells, agents as inset squares on top."""
    goal_team = np.asarray(goal_team, dtype=np.int64)
    covered = np.asarray(covered, dtype=bool)
    positions = np.asarray(positions, dtype=np.int64).reshape(-1, 2)
    teams = np.asarray(teams, dtype=np.int64).reshape(-1)
    committed = np.asarray(committed, dtype=bool).reshape(-1)
    h, w = goal_team.shape
    if covered.shape != (h, w) or (obstacles is not None and np.shape(obstacles) != (h, w)):
        raise ValueError("goal_team, covered and obstacles must share one (H, W) shape")
    if not len(positions) == len(teams) == len(committed):
        raise ValueError("positions, teams and committed must have one row per agent")
    cp = default_cell_px(h, w) if cell_px is None else int(cell_px)
    if cp < 1:
        raise ValueError(f"cell_px must be >= 1, got {cp}")
    n_teams = int(max(goal_team.max(initial=-1), teams.max(initial=-1))) + 1

    base = np.empty((h, w, 3), dtype=np.uint8)
    base[:] = BACKGROUND
    is_goal = goal_team >= 0
    if n_teams:
        base[is_goal & ~covered] = _table(n_teams, "goal")[goal_team[is_goal & ~covered]]
        base[is_goal & covered] = _table(n_teams, "covered")[goal_team[is_goal & covered]]
    if obstacles is not None:
        base[np.asarray(obstacles, dtype=bool)] = OBSTACLE

    agent = np.zeros((h, w, 3), dtype=np.uint8)
    has_agent = np.zeros((h, w), dtype=bool)
    if len(positions):
        colour = np.where(committed[:, None], _table(n_teams, "committed")[teams],
                          _table(n_teams, "agent")[teams])
        agent[positions[:, 0], positions[:, 1]] = colour
        has_agent[positions[:, 0], positions[:, 1]] = True

    # Agents are inset so the goal colour under them stays visible when cells are big enough.
    inset = np.ones((cp, cp), dtype=bool)
    if cp >= 4:
        m = max(1, cp // 6)
        inset[:] = False
        inset[m:cp - m, m:cp - m] = True
    up = np.ones((cp, cp, 1), dtype=np.uint8)
    big_base = np.kron(base, up)
    big_agent = np.kron(agent, up)
    draw = np.kron(has_agent, np.ones((cp, cp), dtype=bool)) & np.tile(inset, (h, w))
    img = np.where(draw[..., None], big_agent, big_base)
    return Image.fromarray(img)


def save_png(frame: Image.Image, path: str | os.PathLike[str]) -> None:
    """Write one frame as a PNG, creating the folder if needed."""
    os.makedirs(os.path.dirname(os.fspath(path)) or ".", exist_ok=True)
    frame.save(path, format="PNG")


def save_gif(
    frames: Sequence[Image.Image], path: str | os.PathLike[str], fps: float = 10
) -> None:
    """Write frames as a looping GIF at fps (Pillow merges identical consecutive frames, adding
    their durations, so the playing time is always len(frames) / fps)."""
    if not frames:
        raise ValueError("save_gif needs at least one frame")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    os.makedirs(os.path.dirname(os.fspath(path)) or ".", exist_ok=True)
    frames[0].save(path, format="GIF", save_all=True, append_images=list(frames[1:]),
                   duration=max(1, round(1000 / fps)), loop=0)


def plot_completion(
    curves: Mapping[str, Sequence[float]], path: str | os.PathLike[str], title: str = ""
) -> None:
    """Write a PNG of completion (0..1) against step, one line per curve."""
    # Figure + the Agg canvas directly: no global pyplot state or backend switch for callers.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for name, ys in curves.items():
        ax.plot(np.arange(len(ys)), np.asarray(ys, dtype=float), label=name)
    ax.axhline(0.85, color="grey", linestyle="--", linewidth=1, label="success (0.85)")
    ax.set_ylim(0.0, 1.02)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("step")
    ax.set_ylabel("completion")
    if title:
        ax.set_title(title)
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.fspath(path)) or ".", exist_ok=True)
    fig.savefig(os.fspath(path), format="png")
