"""Named evaluation shapes and bitmap-font text rasterised to boolean goal masks."""

from __future__ import annotations

import numpy as np

from mapf.world.font import FONT_HEIGHT, FONT_WIDTH, glyph

SHAPES: tuple[str, ...] = ("x", "o", "house", "dolphin", "mandala")


# ---------------------------------------------------------------- raster primitives


def stroke_width(height: int, width: int) -> int:
    """Outline thickness for a grid: 1 cell up to ~110, 2 at 150, growing linearly beyond."""
    return max(1, int(min(height, width) / 75 + 0.5))


def draw_segments(mask: np.ndarray, seg: np.ndarray, thickness: int = 1) -> None:
    """Draw segments (m, 2, 2) of (row, col) endpoints into mask in place; off-grid cells clip.

    DDA with at most one cell per step along each segment's major axis, so a 1-thick line is
    8-connected, and ``thickness`` cells are stacked along the minor axis (Murphy-style), so a
    thick diagonal costs as many cells per row as a thick horizontal does per column.
    """
    seg = np.asarray(seg, dtype=float).reshape(-1, 2, 2)
    if seg.size == 0:
        return
    a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    n = np.maximum(np.ceil(np.abs(d).max(axis=1)).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(a)), n + 1)
    k = np.arange(idx.size) - np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
    pts = a[idx] + d[idx] * (k / n[idx])[:, None]
    minor_is_row = (np.abs(d[:, 1]) >= np.abs(d[:, 0]))[idx]
    off = np.arange(thickness) - (thickness - 1) / 2.0
    rows = pts[:, :1] + np.where(minor_is_row[:, None], off, 0.0)
    cols = pts[:, 1:] + np.where(minor_is_row[:, None], 0.0, off)
    r = np.floor(rows + 0.5).astype(np.int64).ravel()
    c = np.floor(cols + 0.5).astype(np.int64).ravel()
    ok = (r >= 0) & (r < mask.shape[0]) & (c >= 0) & (c < mask.shape[1])
    mask[r[ok], c[ok]] = True


def draw_polyline(
    mask: np.ndarray, points: np.ndarray, thickness: int = 1, closed: bool = False
) -> None:
    """Draw a polyline through points (m, 2) of (row, col), optionally closing it."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if closed:
        p = np.vstack([p, p[:1]])
    if len(p) == 1:
        p = np.vstack([p, p])
    draw_segments(mask, np.stack([p[:-1], p[1:]], axis=1), thickness)


def catmull_rom(points: np.ndarray, per_segment: int = 12) -> np.ndarray:
    """Closed uniform Catmull-Rom spline through points; a repeated point makes a sharp corner."""
    p = np.asarray(points, dtype=float)
    p0, p1, p2, p3 = (np.roll(p, -s, axis=0) for s in (-1, 0, 1, 2))
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)[None, :, None]
    out = 0.5 * (
        2 * p1[:, None]
        + (p2 - p0)[:, None] * t
        + (2 * p0 - 5 * p1 + 4 * p2 - p3)[:, None] * t**2
        + (3 * p1 - p0 - 3 * p2 + p3)[:, None] * t**3
    )
    return out.reshape(-1, 2)


class _Frame:
    """Maps unit-square coordinates (x right, y down, in [0, 1]) onto the grid's centred square."""

    def __init__(self, height: int, width: int) -> None:
        self.side = min(height, width) - 1
        self.r0, self.c0 = (height - 1 - self.side) / 2, (width - 1 - self.side) / 2

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        return np.stack([self.r0 + xy[..., 1] * self.side, self.c0 + xy[..., 0] * self.side], -1)


# ---------------------------------------------------------------- named shapes


def _x(mask: np.ndarray, f: _Frame, t: int) -> None:
    m = 0.06  # margin calibrated so the 150x150 X has ~525 cells (the paper runs 550 agents)
    draw_segments(mask, f(np.array([[[m, m], [1 - m, 1 - m]], [[1 - m, m], [m, 1 - m]]])), t)


def _o(mask: np.ndarray, f: _Frame, t: int) -> None:
    # Radius calibrated so the ring has about as many cells as the X at the same size.
    ang = np.linspace(0.0, 2 * np.pi, max(16, int(2 * np.pi * 0.31 * f.side) + 1))
    draw_polyline(mask, _polar(f, np.full_like(ang, 0.31), ang), t, closed=True)


def _house(mask: np.ndarray, f: _Frame, t: int) -> None:
    body = [[0.2, 0.45], [0.8, 0.45], [0.8, 0.92], [0.2, 0.92]]
    roof = [[0.12, 0.45], [0.5, 0.1], [0.88, 0.45]]
    door = [[0.43, 0.92], [0.43, 0.68], [0.57, 0.68], [0.57, 0.92]]
    draw_polyline(mask, f(np.array(body)), t, closed=True)
    draw_polyline(mask, f(np.array(roof)), t, closed=True)
    draw_polyline(mask, f(np.array(door)), t)


# Dolphin side profile in body coordinates: x from tail (0) to snout (1), y up (dorsal > 0).
# Points listed twice are sharp corners of the spline (fin and fluke tips, fluke notch).
_DOLPHIN = np.array([
    [1.0, -0.01], [0.975, 0.012], [0.935, 0.022], [0.905, 0.03], [0.885, 0.06], [0.85, 0.095],
    [0.80, 0.118], [0.72, 0.13], [0.62, 0.13], [0.56, 0.125], [0.51, 0.17], [0.46, 0.23],
    [0.40, 0.28], [0.40, 0.28], [0.425, 0.21], [0.43, 0.15], [0.415, 0.115], [0.33, 0.09],
    [0.24, 0.06], [0.16, 0.035], [0.10, 0.022], [0.07, 0.025], [0.035, 0.07], [0.0, 0.13],
    [0.0, 0.13], [0.025, 0.06], [0.04, 0.005], [0.04, 0.005], [0.025, -0.05], [0.0, -0.12],
    [0.0, -0.12], [0.035, -0.065], [0.07, -0.022], [0.10, -0.02], [0.16, -0.03], [0.24, -0.05],
    [0.34, -0.08], [0.46, -0.10], [0.58, -0.105], [0.66, -0.10], [0.60, -0.20], [0.60, -0.20],
    [0.67, -0.16], [0.72, -0.09], [0.80, -0.07], [0.87, -0.045], [0.92, -0.03], [0.96, -0.022],
    [0.985, -0.017],
])
_DOLPHIN_MOUTH = np.array([[0.975, -0.013], [0.92, -0.012], [0.895, 0.0]])


def _dolphin(mask: np.ndarray, f: _Frame, t: int) -> None:
    # Bend the straight profile along an arc (back convex) and tilt it, like a leaping dolphin;
    # depth and fit are calibrated so 150x150 has ~864 cells (the paper's dolphin).
    bend, tilt, depth, fit = 1.2, 0.15, 1.15, 0.97
    parts = [catmull_rom(_DOLPHIN), _DOLPHIN_MOUTH, np.array([[0.85, 0.05]])]  # outline, mouth, eye
    pts = np.vstack(parts) * [1.0, depth]
    rad = 1.0 / bend
    phi = (pts[:, 0] - 0.5) * bend
    x, y = (rad + pts[:, 1]) * np.sin(phi), (rad + pts[:, 1]) * np.cos(phi)
    x, y = np.cos(tilt) * x - np.sin(tilt) * y, np.sin(tilt) * x + np.cos(tilt) * y
    xy = np.stack([x, -y], axis=1)  # flip to y-down
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    xy = f((xy - (lo + hi) / 2) * (fit / (hi - lo).max()) + 0.5)
    n0, n1 = len(parts[0]), len(parts[0]) + len(parts[1])
    draw_polyline(mask, xy[:n0], t, closed=True)
    draw_polyline(mask, xy[n0:n1], t)
    draw_polyline(mask, xy[n1:], t + 1)


def _polar(f: _Frame, rad: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Cell coordinates of polar points around the grid centre, radius in unit-square units."""
    return f(np.stack([0.5 + rad * np.sin(ang), 0.5 - rad * np.cos(ang)], axis=-1))


def _mandala(mask: np.ndarray, f: _Frame, t: int) -> None:
    # Outer radius (a fraction of the square) calibrated so 150x150 has ~1669 cells (the paper's);
    # the other radii are fractions of it, w0 is the petals' angular half-width.
    big, mid, core, n_pet, w0, tip = 0.28, 0.4, 0.12, 8, 0.2, 0.95
    if big * f.side < 15:  # too few cells for petals: a larger wheel (rings, spokes) reads better
        full = np.linspace(0.0, 2 * np.pi, max(16, int(2 * np.pi * 0.45 * f.side) + 1))
        for r in (0.45, 0.15):
            draw_polyline(mask, _polar(f, np.full_like(full, r), full), t, closed=True)
        draw_segments(mask, _polar(f, np.array([0.15, 0.45]), np.arange(8)[:, None] * np.pi / 4), t)
        return
    full = np.linspace(0.0, 2 * np.pi, max(16, int(2 * np.pi * big * f.side) + 1))
    for r in (1.0, mid, core):
        draw_polyline(mask, _polar(f, np.full_like(full, r * big), full), t, closed=True)
    u = np.linspace(0.0, 1.0, max(8, int(big * f.side)))
    w = w0 * np.sin(np.pi * u)
    rad = big * (mid + (tip - mid) * np.concatenate([u, u[::-1]]))
    axis = np.arange(n_pet)[:, None] * 2 * np.pi / n_pet
    petals = _polar(f, rad, axis + np.concatenate([w, -w[::-1]]))  # lens-shaped, (n_pet, m, 2)
    draw_segments(mask, np.stack([petals[:, :-1], petals[:, 1:]], axis=2), t)
    axis = axis + np.pi / n_pet  # rays between the petals, from the core to the middle ring
    draw_segments(mask, _polar(f, np.array([core, mid]) * big, axis), t)


_DRAW = {"x": _x, "o": _o, "house": _house, "dolphin": _dolphin, "mandala": _mandala}


def shape_mask(name: str, height: int, width: int) -> np.ndarray:
    """Bool (H, W) outline of a named shape, centred, aspect kept, stroke scaled to the grid."""
    if name not in _DRAW:
        raise ValueError(f"unknown shape {name!r}; known shapes: {', '.join(SHAPES)}")
    check_size(height, width)
    mask = np.zeros((height, width), dtype=bool)
    _DRAW[name](mask, _Frame(height, width), stroke_width(height, width))
    return mask


def check_size(height: int, width: int) -> None:
    """ValueError unless the grid is at least 3x3."""
    if height < 3 or width < 3:
        raise ValueError(f"grid {height}x{width} is too small (need at least 3x3)")


# ---------------------------------------------------------------- text


def _glyph_segments(bitmap: np.ndarray) -> np.ndarray:
    """Segments (m, 2, 2) in pixel units joining neighbouring on-pixels, i.e. a stroke skeleton."""
    on = np.pad(bitmap, 1)
    segs = []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        nb = np.roll(np.roll(on, -dr, 0), -dc, 1)
        link = on & nb
        if dr and dc:  # a diagonal only where no orthogonal path already joins the two pixels
            link &= ~np.roll(on, -dc, 1) & ~np.roll(on, -dr, 0)
        r, c = np.nonzero(link)
        segs.append(np.stack([np.stack([r, c], 1), np.stack([r + dr, c + dc], 1)], 1))
    r, c = np.nonzero(bitmap & ~_has_neighbour(bitmap))  # isolated dots
    segs.append(np.stack([np.stack([r + 1, c + 1], 1)] * 2, 1))
    return np.concatenate(segs).astype(float) - 1.0


def _has_neighbour(b: np.ndarray) -> np.ndarray:
    p = np.pad(b, 1)
    h, w = b.shape
    return np.any([p[1 + dr:1 + dr + h, 1 + dc:1 + dc + w] for dr in (-1, 0, 1)
                   for dc in (-1, 0, 1) if dr or dc], axis=0)


def draw_text(
    mask: np.ndarray, text: str, top: float, left: float, scale: float, thickness: int = 1
) -> None:
    """Draw text (``\\n`` separates lines) with its top-left pixel at (top, left), in place."""
    segs = []
    for li, line in enumerate(text.split("\n")):
        for ci, ch in enumerate(line):
            s = _glyph_segments(glyph(ch))
            segs.append(s + np.array([li * (FONT_HEIGHT + 1), ci * (FONT_WIDTH + 1)]))
    if segs:
        draw_segments(mask, np.concatenate(segs) * scale + np.array([top, left]), thickness)


def text_mask(text: str, height: int, width: int) -> np.ndarray:
    """Bool (H, W) mask of text in the embedded 5x7 font, scaled to fit with a margin."""
    check_size(height, width)
    for ch in text.replace("\n", ""):
        glyph(ch)  # raises ValueError naming an unsupported character
    lines = text.split("\n")
    if not text.strip():
        raise ValueError("text is empty")
    n_rows = len(lines) * (FONT_HEIGHT + 1) - 1
    n_cols = max(len(line) for line in lines) * (FONT_WIDTH + 1) - 1
    margin = max(1, round(0.05 * min(height, width)))
    base = stroke_width(height, width)
    room = np.array([height, width]) - 2 * margin - base
    scale = float(min(room[0] / (n_rows - 1), room[1] / (n_cols - 1)))
    if scale < 1.0:
        raise ValueError(f"text {text!r} does not fit a {height}x{width} grid")
    # Strokes thicken with the letter scale but stay thinner than the gaps between them.
    t = max(1, min(max(base, round(scale / 5)), int(scale / 2)))
    top = (height - 1 - (n_rows - 1) * scale) / 2
    left = (width - 1 - (n_cols - 1) * scale) / 2
    mask = np.zeros((height, width), dtype=bool)
    draw_text(mask, text, top, left, scale, t)
    return mask
