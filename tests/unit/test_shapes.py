"""Named shapes, text masks, raster primitives and pattern-file loading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mapf.world.font import CHARS, glyph
from mapf.world.pattern_files import load_pattern_file
from mapf.world.shapes import SHAPES, draw_segments, draw_text, shape_mask, stroke_width, text_mask


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_shape_names() -> None:
    assert SHAPES == ("x", "o", "house", "dolphin", "mandala")


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("size", [(16, 16), (24, 24), (150, 150), (30, 50), (90, 40)])
def test_shapes_non_empty_and_sized(name: str, size: tuple[int, int]) -> None:
    m = shape_mask(name, *size)
    assert m.shape == size and m.dtype == bool
    assert m.sum() >= 10


@pytest.mark.parametrize("name", SHAPES)
def test_non_square_shapes_stay_in_the_centred_square(name: str) -> None:
    m = shape_mask(name, 30, 60)
    assert not m[:, :15].any() and not m[:, 45:].any()
    assert np.array_equal(m[:, 15:45], shape_mask(name, 30, 30))


def test_calibrated_sizes_at_150() -> None:
    counts = {n: int(shape_mask(n, 150, 150).sum()) for n in SHAPES}
    assert 500 <= counts["x"] <= 550  # the paper runs 550 agents on X at 150x150
    assert abs(counts["o"] - counts["x"]) <= 0.1 * counts["x"]
    assert abs(counts["dolphin"] - 864) <= 0.1 * 864
    assert abs(counts["mandala"] - 1669) <= 0.1 * 1669
    assert counts["house"] > counts["x"]


def test_cell_counts_grow_with_the_grid() -> None:
    for n in SHAPES:
        counts = [shape_mask(n, s, s).sum() for s in (24, 60, 150)]
        assert counts == sorted(counts) and len(set(counts)) == 3


@pytest.mark.parametrize("name", ["x", "o"])
def test_symmetric_shapes(name: str) -> None:
    m = shape_mask(name, 150, 150)
    assert _iou(m, m[:, ::-1]) > 0.9
    assert _iou(m, m[::-1, :]) > 0.9


def test_x_hits_its_centre_and_corners_only() -> None:
    m = shape_mask("x", 150, 150)
    assert m[74:76, 74:76].any()
    for r, c in ((10, 10), (10, 139), (139, 10), (139, 139)):
        assert m[r - 2:r + 3, c - 2:c + 3].any()
    assert not m[74, 10] and not m[10, 74]  # edge midpoints are empty


def test_o_is_a_ring() -> None:
    m = shape_mask("o", 150, 150)
    assert not m[60:90, 60:90].any()  # hollow
    assert m[74:76, :40].any() and m[74:76, 110:].any()


def test_stroke_width_scales() -> None:
    assert [stroke_width(s, s) for s in (16, 24, 60, 150, 300)] == [1, 1, 1, 2, 4]
    assert stroke_width(150, 40) == 1  # the short side decides


def test_unknown_shape_lists_names() -> None:
    with pytest.raises(ValueError, match="dolphin"):
        shape_mask("triangle", 24, 24)


def test_draw_segments_hand_computed() -> None:
    m = np.zeros((6, 7), dtype=bool)
    draw_segments(m, np.array([[[2, 1], [2, 5]]]), 1)
    assert np.argwhere(m).tolist() == [[2, c] for c in range(1, 6)]
    m[:] = False
    draw_segments(m, np.array([[[0, 0], [4, 4]]]), 1)
    assert np.array_equal(m[:5, :5], np.eye(5, dtype=bool))
    m[:] = False
    draw_segments(m, np.array([[[2, 1], [2, 3]]]), 2)  # thick horizontal: stacked rows
    assert np.argwhere(m).tolist() == [[2, 1], [2, 2], [2, 3], [3, 1], [3, 2], [3, 3]]
    m[:] = False
    draw_segments(m, np.array([[[-3, -3], [1, 1]]]), 1)  # off-grid part is clipped
    assert np.argwhere(m).tolist() == [[0, 0], [1, 1]]


def test_font_has_required_chars() -> None:
    for ch in "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 .!?-":
        assert ch in CHARS
    assert glyph("A").shape == (7, 5) and int(glyph("A").sum()) == 18
    assert np.array_equal(glyph("a"), glyph("A"))
    assert not glyph(" ").any()


def test_text_at_scale_one_reproduces_the_bitmaps() -> None:
    m = np.zeros((7, 11), dtype=bool)
    draw_text(m, "AB", 0, 0, 1.0, 1)
    assert np.array_equal(m[:, :5], glyph("A"))
    assert not m[:, 5].any()
    assert np.array_equal(m[:, 6:], glyph("B"))


def test_text_masks() -> None:
    ab, ba = text_mask("AB", 24, 24), text_mask("BA", 24, 24)
    assert ab.shape == (24, 24) and ab.any()
    assert not np.array_equal(ab, ba)
    assert np.array_equal(text_mask("ab", 24, 24), ab)
    big = text_mask("HI", 150, 150)
    assert 2 * ab.sum() < big.sum()  # strokes and size scale with the grid
    assert not big[:7].any() and not big[-7:].any()  # margin
    two_lines = text_mask("A\nB", 60, 30)
    assert two_lines[:30].any() and two_lines[30:].any()


def test_text_errors() -> None:
    with pytest.raises(ValueError, match="'~'"):
        text_mask("A~B", 24, 24)
    with pytest.raises(ValueError):
        text_mask("   ", 24, 24)
    with pytest.raises(ValueError, match="fit"):
        text_mask("THIS TEXT IS FAR TOO LONG", 16, 16)


def test_npy_round_trip_and_resize(tmp_path: Path) -> None:
    mask = np.zeros((10, 10), dtype=bool)
    mask[3, :] = True
    np.save(tmp_path / "m.npy", mask)
    assert np.array_equal(load_pattern_file(tmp_path / "m.npy", 10, 10), mask)
    small = load_pattern_file(str(tmp_path / "m.npy"), 5, 5)  # rows 2-3 -> row 1
    assert np.argwhere(small.any(axis=1)).ravel().tolist() == [1] and small[1].all()
    big = load_pattern_file(tmp_path / "m.npy", 20, 20)  # row 3 -> rows 6, 7
    assert np.argwhere(big.any(axis=1)).ravel().tolist() == [6, 7]
    np.save(tmp_path / "i.npy", mask.astype(np.int32))
    assert np.array_equal(load_pattern_file(tmp_path / "i.npy", 10, 10), mask)


def test_png_round_trip(tmp_path: Path) -> None:
    rgba = np.full((20, 20, 4), 255, dtype=np.uint8)
    rgba[:, 7, :3] = 0  # a one-pixel black line must survive shrinking
    rgba[2, 15] = (0, 0, 0, 0)  # transparent black is not a goal
    rgba[5, 12, :3] = (200, 200, 200)  # light grey is not a goal
    Image.fromarray(rgba).save(tmp_path / "p.png")
    m = load_pattern_file(tmp_path / "p.png", 10, 10)
    assert np.argwhere(m).tolist() == [[r, 3] for r in range(10)]
    m = load_pattern_file(tmp_path / "p.png", 40, 30)
    assert np.unique(np.argwhere(m)[:, 1]).tolist() == [10, 11] and m.any(axis=1).all()
    Image.fromarray(rgba[..., :3]).convert("L").save(tmp_path / "p.bmp")
    assert load_pattern_file(tmp_path / "p.bmp", 20, 20)[:, 7].all()


def test_pattern_file_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_pattern_file(tmp_path / "nope.npy", 10, 10)
    np.save(tmp_path / "3d.npy", np.ones((2, 3, 3), dtype=bool))
    with pytest.raises(ValueError, match="2-D"):
        load_pattern_file(tmp_path / "3d.npy", 10, 10)
    np.save(tmp_path / "s.npy", np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(ValueError, match="dtype"):
        load_pattern_file(tmp_path / "s.npy", 10, 10)
    np.save(tmp_path / "two.npy", np.full((3, 3), 2))
    with pytest.raises(ValueError, match="0 and 1"):
        load_pattern_file(tmp_path / "two.npy", 10, 10)
    np.save(tmp_path / "empty.npy", np.zeros((3, 3), dtype=bool))
    with pytest.raises(ValueError, match="no goal"):
        load_pattern_file(tmp_path / "empty.npy", 10, 10)
    Image.new("RGB", (8, 8), "white").save(tmp_path / "white.png")
    with pytest.raises(ValueError, match="no goal"):
        load_pattern_file(tmp_path / "white.png", 10, 10)
    (tmp_path / "junk.png").write_bytes(b"not an image")
    with pytest.raises(ValueError, match="image"):
        load_pattern_file(tmp_path / "junk.png", 10, 10)


def test_the_shipped_example_pattern_loads_as_a_closed_outline() -> None:
    """examples/patterns/star.png (the README's --pattern-file example): dark pixels are goals."""
    from scipy import ndimage

    path = Path(__file__).resolve().parents[2] / "examples" / "patterns" / "star.png"
    mask = load_pattern_file(path, 120, 120)
    assert 500 < mask.sum() < 0.2 * mask.size
    # An outline: one piece of goals, and it closes around an inside that no goal fills.
    assert ndimage.label(mask)[1] == 1
    assert ndimage.label(~mask)[1] == 2
