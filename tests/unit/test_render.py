"""Frame rendering colours and sizes, GIF/PNG writing, completion plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mapf.world.render import (
    BACKGROUND,
    OBSTACLE,
    default_cell_px,
    plot_completion,
    render_frame,
    save_gif,
    save_png,
    team_colours,
)


def _scene(h: int = 12, w: int = 16) -> dict[str, np.ndarray]:
    goal_team = np.full((h, w), -1, dtype=np.int64)
    goal_team[2, 3:8] = 0
    goal_team[9, 10] = 1
    covered = np.zeros((h, w), dtype=bool)
    covered[2, 3] = True
    obstacles = np.zeros((h, w), dtype=bool)
    obstacles[6, 0:4] = True
    return {
        "goal_team": goal_team,
        "covered": covered,
        "positions": np.array([[2, 3], [0, 0], [11, 15]]),
        "teams": np.array([0, 0, 1]),
        "committed": np.array([True, False, False]),
        "obstacles": obstacles,
    }


def _render(s: dict[str, np.ndarray], cell_px: int | None = None) -> Image.Image:
    return render_frame(s["goal_team"], s["covered"], s["positions"], s["teams"], s["committed"],
                        s["obstacles"], cell_px=cell_px)


def _n_frames(im: Image.Image) -> int:
    return int(im.n_frames)  # type: ignore[attr-defined]  # only multi-frame formats have it


def _centre(img: Image.Image, r: int, c: int, cp: int) -> tuple[int, ...]:
    return tuple(img.getpixel((c * cp + cp // 2, r * cp + cp // 2)))  # type: ignore[arg-type]


def test_palette_hand_computed() -> None:
    t0 = team_colours(0)
    assert t0.agent == (31, 119, 180)
    assert t0.committed == (17, 65, 99)  # 0.55 x agent, rounded
    # 30 % of the way from white to the agent colour (232.5 rounds half to even)
    assert t0.goal == (188, 214, 232)
    assert team_colours(1).agent == (255, 127, 14)
    assert team_colours(9) == team_colours(0)  # palette cycles
    assert len(set(t0)) == 4 and BACKGROUND not in t0 and OBSTACLE not in t0


def test_cell_px_keeps_images_between_300_and_600() -> None:
    for n in (16, 24, 48, 150, 300, 600):
        side = n * default_cell_px(n, n)
        assert 300 <= side <= 600
    assert default_cell_px(2000, 10) == 1


def test_render_sizes_and_colours() -> None:
    s = _scene()
    cp = 10
    img = _render(s, cp)
    assert img.size == (16 * cp, 12 * cp) and img.mode == "RGB"
    t0, t1 = team_colours(0), team_colours(1)
    assert _centre(img, 2, 3, cp) == t0.committed
    assert _centre(img, 0, 0, cp) == t0.agent
    assert _centre(img, 11, 15, cp) == t1.agent
    assert _centre(img, 2, 5, cp) == t0.goal
    assert _centre(img, 9, 10, cp) == t1.goal
    assert _centre(img, 6, 2, cp) == OBSTACLE
    assert _centre(img, 8, 8, cp) == BACKGROUND
    # The agent is inset: the covered goal's colour shows at the cell's corner.
    assert tuple(img.getpixel((3 * cp, 2 * cp))) == t0.covered  # type: ignore[arg-type]
    assert tuple(img.getpixel((0, 0))) == BACKGROUND  # type: ignore[arg-type]


def test_render_default_and_tiny_cells() -> None:
    s = _scene()
    assert _render(s).size == (16 * 37, 12 * 37)
    img = _render(s, 1)
    assert img.size == (16, 12)
    assert img.getpixel((3, 2)) == team_colours(0).committed  # no inset at 1 px


def test_render_rejects_mismatched_inputs() -> None:
    s = _scene()
    with pytest.raises(ValueError):
        _render({**s, "covered": np.zeros((3, 3), dtype=bool)})
    with pytest.raises(ValueError):
        _render({**s, "teams": np.array([0, 1])})


def test_gif_and_png(tmp_path: Path) -> None:
    s = _scene()
    frames = []
    for t in range(5):  # one agent walks right: every frame differs
        pos = s["positions"].copy()
        pos[1] = (0, t)
        frames.append(_render({**s, "positions": pos}, 6))
    save_gif(frames, tmp_path / "sub" / "ep.gif", fps=10)
    with Image.open(tmp_path / "sub" / "ep.gif") as gif:
        assert _n_frames(gif) == 5 and gif.size == frames[0].size
        assert gif.info["duration"] == 100
    save_gif([frames[0]] * 3 + [frames[1]], tmp_path / "dup.gif", fps=5)
    with Image.open(tmp_path / "dup.gif") as gif:
        total = 0
        for i in range(_n_frames(gif)):
            gif.seek(i)
            total += gif.info["duration"]
        assert total == 800  # identical frames may merge, but the playing time is kept
    save_png(frames[2], tmp_path / "f.png")
    with Image.open(tmp_path / "f.png") as png:
        assert np.array_equal(np.asarray(png.convert("RGB")), np.asarray(frames[2]))
    with pytest.raises(ValueError):
        save_gif([], tmp_path / "none.gif")


def test_plot_completion(tmp_path: Path) -> None:
    import matplotlib

    backend = matplotlib.get_backend()
    plot_completion({"dqn": [0.0, 0.4, 0.9, 1.0], "random": [0.0, 0.1]}, tmp_path / "c.png", "X")
    with Image.open(tmp_path / "c.png") as im:
        assert im.size == (600, 400)
        colours = np.asarray(im.convert("RGB")).reshape(-1, 3)
        assert (colours == team_colours(0).agent).all(axis=1).any()  # first curve is drawn
    assert matplotlib.get_backend() == backend


def test_an_uncommitted_agent_on_a_goal_looks_unlike_a_committed_one() -> None:
    # Under commit_on="stay" an agent may stand on an uncovered goal without committing.
    goal_team = np.full((1, 2), 0)
    covered = np.array([[False, True]])
    positions = np.array([[0, 0], [0, 1]])
    for cp in (1, 10):
        img = render_frame(goal_team, covered, positions, np.array([0, 0]),
                           np.array([False, True]), cell_px=cp)
        t0 = team_colours(0)
        centre = cp // 2
        standing = tuple(img.getpixel((centre, centre)))  # type: ignore[arg-type]
        settled = tuple(img.getpixel((cp + centre, centre)))  # type: ignore[arg-type]
        assert standing == t0.agent and settled == t0.committed and standing != settled
        if cp >= 4:  # the open goal shows round the standing agent, the covered one round the other
            assert tuple(img.getpixel((0, 0))) == t0.goal  # type: ignore[arg-type]
            assert tuple(img.getpixel((cp, 0))) == t0.covered  # type: ignore[arg-type]
