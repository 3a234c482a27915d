"""Domain-randomised training patterns: points, strokes, blobs, glyphs, mixtures, enclosures."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import ndimage

from mapf.world.font import FONT_HEIGHT, FONT_WIDTH, VISIBLE_CHARS, glyph
from mapf.world.shapes import draw_polyline, draw_segments, draw_text

_KINDS: tuple[str, ...] = ("points", "strokes", "blobs", "glyphs", "mixture")
_MAX_ELEMENTS = 24  # elements drawn per pattern at most; a budget that small cells never fill


def pattern_kinds() -> tuple[str, ...]:
    """Names accepted by random_pattern_of_kind ("mixture" draws elements of the other kinds)."""
    return _KINDS


def ellipse_points(
    centre: tuple[float, float], radii: tuple[float, float], angle: float = 0.0,
    start: float = 0.0, stop: float = 2 * np.pi,
) -> np.ndarray:
    """Points (m, 2) of (row, col) along a rotated elliptic arc, about one per cell."""
    n = max(8, int(np.ceil(abs(stop - start) * max(radii))) + 1)
    t = np.linspace(start, stop, n)
    y, x = radii[0] * np.sin(t), radii[1] * np.cos(t)
    ca, sa = np.cos(angle), np.sin(angle)
    return np.stack([centre[0] + ca * y + sa * x, centre[1] - sa * y + ca * x], axis=1)


# Each element draws into ``mask`` in place, sized to roughly ``budget`` more cells.
Element = Callable[[np.random.Generator, np.ndarray, int], None]


def _anywhere(rng: np.random.Generator, mask: np.ndarray) -> tuple[float, float]:
    h, w = mask.shape
    return float(rng.uniform(0, h - 1)), float(rng.uniform(0, w - 1))


def _points(rng: np.random.Generator, mask: np.ndarray, budget: int) -> None:
    h, w = mask.shape
    mode = rng.integers(3)
    if mode == 0:  # uniform scatter
        r, c = rng.integers(0, h, budget), rng.integers(0, w, budget)
    elif mode == 1:  # gaussian clusters
        k = int(rng.integers(1, 5))
        centres = rng.uniform([0, 0], [h - 1, w - 1], size=(k, 2))
        sigma = rng.uniform(1.0, max(1.5, min(h, w) / 6), size=(k, 1))
        pick = rng.integers(0, k, budget)
        pts = np.rint(centres[pick] + rng.normal(size=(budget, 2)) * sigma[pick]).astype(np.int64)
        r, c = np.clip(pts[:, 0], 0, h - 1), np.clip(pts[:, 1], 0, w - 1)
    else:  # a random subset of a lattice, like a dotted pattern
        step = int(rng.integers(2, 5))
        rr, cc = np.mgrid[rng.integers(step):h:step, rng.integers(step):w:step]
        idx = rng.permutation(rr.size)[:budget]
        r, c = rr.ravel()[idx], cc.ravel()[idx]
    mask[r, c] = True


def _thickness(rng: np.random.Generator) -> int:
    return 1 if rng.random() < 0.7 else 2


def _strokes(rng: np.random.Generator, mask: np.ndarray, budget: int) -> None:
    h, w = mask.shape
    t = _thickness(rng)
    length = max(2.0, min(budget / t, rng.uniform(0.2, 1.0) * max(h, w)))
    start = np.array(_anywhere(rng, mask))
    mode = rng.integers(3)
    if mode == 0:  # straight line
        a = rng.uniform(0, 2 * np.pi)
        pts = np.stack([start, start + length * np.array([np.sin(a), np.cos(a)])])
    elif mode == 1:  # polyline: a random walk of a few segments
        k = int(rng.integers(2, 6))
        ang = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.normal(0, 1.2, k))
        seg = (length / k) * np.stack([np.sin(ang), np.cos(ang)], axis=1)
        pts = np.vstack([start, start + np.cumsum(seg, axis=0)])
    else:  # circular arc
        rad = rng.uniform(2.0, max(2.5, max(h, w) / 2))
        a0 = rng.uniform(0, 2 * np.pi)
        span = min(length / rad, 2 * np.pi)
        pts = ellipse_points((start[0], start[1]), (rad, rad), 0.0, a0, a0 + span)
    draw_polyline(mask, pts, t)


def _blobs(rng: np.random.Generator, mask: np.ndarray, budget: int) -> None:
    h, w = mask.shape
    cr, cc = _anywhere(rng, mask)
    area = max(4.0, budget * rng.uniform(0.3, 1.0))
    q = rng.uniform(0.3, 1.0)  # aspect ratio
    angle = rng.uniform(0, np.pi)
    mode = rng.integers(5)
    if mode in (0, 1):  # filled ellipse / rectangle, both rotated
        a = min(np.sqrt(area / (np.pi * q)), max(h, w) / 2)
        b = max(0.7, q * a)
        rr, cc_ = np.mgrid[0:h, 0:w]
        y, x = rr - cr, cc_ - cc
        u = np.cos(angle) * y + np.sin(angle) * x
        v = -np.sin(angle) * y + np.cos(angle) * x
        if mode == 0:
            mask |= (u / a) ** 2 + (v / b) ** 2 <= 1.0
        else:
            mask |= (np.abs(u) <= a * 0.9) & (np.abs(v) <= b * 0.9)
    elif mode == 2:  # outlined ellipse: the budget buys perimeter instead of area
        t = _thickness(rng)
        a = min(max(1.5, area / t / (np.pi * (1 + q))), max(h, w) / 2)
        draw_polyline(mask, ellipse_points((cr, cc), (a, max(1.0, q * a)), angle), t, closed=True)
    elif mode == 3:  # outlined rectangle
        t = _thickness(rng)
        a = min(max(1.5, area / t / (2 * (1 + q))), max(h, w) / 2)
        corners = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]]) * [max(1.0, q * a), a]
        draw_polyline(mask, corners + [cr, cc], t, closed=True)
    else:  # random-walk blob, optionally thickened
        n = max(2, int(area * rng.uniform(0.5, 1.0)))
        steps = np.array([[0, 1], [0, -1], [1, 0], [-1, 0]])[rng.integers(0, 4, n)]
        walk = np.cumsum(steps, axis=0) + np.array([int(cr), int(cc)])
        walk = np.clip(walk, 0, [h - 1, w - 1])  # a wall reflects nothing; the walk just slides
        mask[walk[:, 0], walk[:, 1]] = True
        if rng.random() < 0.5:
            draw_segments(mask, np.stack([walk, walk + [0, 1]], axis=1), 1)


def _glyphs(rng: np.random.Generator, mask: np.ndarray, budget: int) -> None:
    h, w = mask.shape
    max_scale = min((h - 1) / (FONT_HEIGHT - 1), (w - 1) / (FONT_WIDTH - 1))
    if max_scale < 1.0:  # grid too small for a glyph
        _strokes(rng, mask, budget)
        return
    ch = VISIBLE_CHARS[rng.integers(len(VISIBLE_CHARS))]
    t = _thickness(rng)
    # A glyph costs about (pixels x scale x thickness) cells; stay near the budget.
    scale_for_budget = budget / (1.2 * max(1, int(glyph(ch).sum())) * t)
    scale = rng.uniform(1.0, max(1.0, min(max_scale, scale_for_budget)))
    if scale < 2 * t:  # strokes must stay thinner than the gaps between them
        t = 1
    top = rng.uniform(0, (h - 1) - (FONT_HEIGHT - 1) * scale)
    left = rng.uniform(0, (w - 1) - (FONT_WIDTH - 1) * scale)
    draw_text(mask, ch, top, left, scale, t)


_ELEMENTS: dict[str, Element] = {
    "points": _points, "strokes": _strokes, "blobs": _blobs, "glyphs": _glyphs,
}


def _outside(mask: np.ndarray) -> np.ndarray:
    """The largest 4-connected region of non-goal cells (where most agents start)."""
    labels, count = ndimage.label(~mask)
    if count == 0:
        return np.zeros_like(mask)
    sizes = np.bincount(labels.ravel())[1:]
    return labels == 1 + int(sizes.argmax())


def coverable(mask: np.ndarray) -> np.ndarray:
    """Keep the goals that touch the outside region.

    An agent commits on the first uncovered goal it steps on, so a goal whose every neighbour
    is another goal (the inside of a filled blob) can never be reached once its rim is covered:
    it would cap completion for every policy. Filled shapes become their outlines.
    """
    if not mask.any():
        return mask.copy()
    outside = np.pad(_outside(mask), 1)
    touches = outside[:-2, 1:-1] | outside[2:, 1:-1] | outside[1:-1, :-2] | outside[1:-1, 2:]
    return mask & touches


def _fit_count(
    rng: np.random.Generator, mask: np.ndarray, min_goals: int, max_goals: int
) -> np.ndarray:
    """Randomly drop cells above max_goals, or add scattered outside cells below min_goals."""
    flat = mask.ravel().copy()
    on = np.flatnonzero(flat)
    if on.size > max_goals:
        flat[rng.choice(on, on.size - max_goals, replace=False)] = False
    elif on.size < min_goals:
        off = np.flatnonzero(_outside(mask).ravel())
        if off.size < min_goals - on.size:
            off = np.flatnonzero(~flat)
        flat[rng.choice(off, min_goals - on.size, replace=False)] = True
    return flat.reshape(mask.shape)


def random_pattern_of_kind(
    rng: np.random.Generator, kind: str, height: int, width: int, max_goals: int,
    min_goals: int = 1, inner_goals: bool = False,
) -> np.ndarray:
    """Bool (H, W) random pattern of one kind with between min_goals and max_goals goals.

    `inner_goals` keeps the goals that touch no outside cell (the middle of a filled blob, the
    inner layer of a closed thick outline): under the "stay" rule agents cross uncovered goals,
    so they can be reached; without it the pattern keeps only what `coverable` keeps.
    """
    if kind not in _KINDS:
        raise ValueError(f"unknown pattern kind {kind!r}; known kinds: {', '.join(_KINDS)}")
    if height < 1 or width < 1:
        raise ValueError(f"grid {height}x{width} must be at least 1x1")
    if not 1 <= min_goals <= max_goals:
        raise ValueError(f"need 1 <= min_goals <= max_goals, got {min_goals}, {max_goals}")
    max_goals = min(max_goals, height * width)
    min_goals = min(min_goals, max_goals)
    target = int(rng.integers(min_goals, max_goals + 1))
    mask = np.zeros((height, width), dtype=bool)
    choices = list(_ELEMENTS.values()) if kind == "mixture" else [_ELEMENTS[kind]]
    # A mixture splits the budget over its first few elements so no single one takes it all.
    parts = int(rng.integers(2, 5)) if kind == "mixture" else 1
    for i in range(_MAX_ELEMENTS):
        have = int(mask.sum())
        if have >= target:
            break
        budget = -(-(target - have) // max(1, parts - i))
        choices[rng.integers(len(choices))](rng, mask, budget)
    return _fit_count(rng, mask if inner_goals else coverable(mask), min_goals, max_goals)


def random_pattern(
    rng: np.random.Generator, height: int, width: int, max_goals: int, min_goals: int = 1,
    inner_goals: bool = False,
) -> np.ndarray:
    """Bool (H, W) training pattern of a random kind; a fresh draw every call."""
    kind = _KINDS[rng.integers(len(_KINDS))]
    return random_pattern_of_kind(rng, kind, height, width, max_goals, min_goals, inner_goals)


def enclosed_pattern(
    rng: np.random.Generator, height: int, width: int, max_goals: int, min_goals: int = 1,
    span: float | None = None,
) -> np.ndarray:
    """Bool (H, W): a closed outline (ellipse or rectangle, 1–2 cells thick) with a random
    pattern of any kind inside it, its goals kept whether or not they touch the outside.

    The test shapes (a mandala's outer circle, a house's walls) enclose far more goals than
    the agents who start inside: the team must cross the outline before it closes, which a
    draw of `random_pattern` (outlines are drawn empty) never asks of it.

    By default the outline's size follows from the goal budget (30–60 % of it), so on a
    training grid it stays small and its inside lies within one view. With `span` the outline
    spans that fraction of the grid's side instead, and its inside holds 0.5–2 × the
    outline's goals (at most a quarter of the inside, as a mandala's circle holds about 2 ×
    its own goals): the goal count then follows from the outline, not from `max_goals`.
    """
    if span is not None:
        return _spanning_enclosure(rng, height, width, span)
    if not 1 <= min_goals <= max_goals:
        raise ValueError(f"need 1 <= min_goals <= max_goals, got {min_goals}, {max_goals}")
    max_goals = min(max_goals, height * width)
    target = int(rng.integers(min(min_goals, max_goals), max_goals + 1))
    t = _thickness(rng)
    q = rng.uniform(0.6, 1.0)
    # The outline takes 30–60 % of the goals; its size follows from that budget.
    perimeter = max(8.0, target * rng.uniform(0.3, 0.6) / t)
    a = float(np.clip(perimeter / (np.pi * (1 + q)), 2.0, 0.48 * min(height, width)))
    centre = (rng.uniform(a * q + 1, height - 2 - a * q) if height > 2 * a * q + 3 else height / 2,
              rng.uniform(a + 1, width - 2 - a) if width > 2 * a + 3 else width / 2)
    ring = _outline(rng, height, width, centre, (a * q, a), t)
    inside = ndimage.binary_fill_holes(ring) & ~ring
    _fill_inside(rng, ring, inside, target - int(ring.sum()))
    return _fit_count(rng, ring, min(min_goals, max_goals), max_goals)


def _spanning_enclosure(
    rng: np.random.Generator, height: int, width: int, span: float
) -> np.ndarray:
    """`enclosed_pattern` with an outline spanning `span` of the side, filled 0.5–2 × it."""
    if not 0 < span <= 1:
        raise ValueError(f"span must lie in (0, 1], got {span}")
    t, q = _thickness(rng), rng.uniform(0.6, 1.0)
    a = float(np.clip(span * min(height, width) / 2, 2.0, 0.48 * min(height, width)))
    centre = ((height - 1) / 2 + rng.uniform(-1, 1) * max(0.0, height / 2 - 1 - a * q),
              (width - 1) / 2 + rng.uniform(-1, 1) * max(0.0, width / 2 - 1 - a))
    ring = _outline(rng, height, width, centre, (a * q, a), t)
    inside = ndimage.binary_fill_holes(ring) & ~ring
    want = min(int(round(ring.sum() * rng.uniform(0.5, 2.0))), int(inside.sum()) // 4)
    _fill_inside(rng, ring, inside, want)
    return ring


def _outline(
    rng: np.random.Generator, height: int, width: int, centre: tuple[float, float],
    axes: tuple[float, float], t: int,
) -> np.ndarray:
    """A closed ellipse or rectangle `t` cells thick (half and half)."""
    ring = np.zeros((height, width), dtype=bool)
    if rng.random() < 0.5:
        draw_polyline(ring, ellipse_points(centre, axes, rng.uniform(0, np.pi)), t, closed=True)
    else:
        corners = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]]) * list(axes)
        draw_polyline(ring, corners + centre, t, closed=True)
    return ring


def _fill_inside(rng: np.random.Generator, ring: np.ndarray, inside: np.ndarray, rest: int) -> None:
    """Add to `ring` (in place) about `rest` goals of random kinds inside the outline."""
    rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
    if rest > 0 and rows.size:
        # Drawn on the interior's bounding box, so the budget lands inside the outline.
        box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        room = inside[box]
        h, w = room.shape
        want = min(rest, int(room.sum()))
        content = np.zeros_like(room)
        for _ in range(4):  # elements falling outside the outline are lost: draw again
            have = int(content.sum())
            if have >= want:
                break
            kind = _KINDS[rng.integers(len(_KINDS))]
            n = min(want - have, room.size)
            content |= random_pattern_of_kind(rng, kind, h, w, n, n, True) & room
        ring[box] |= _fit_count(rng, content, 1, want) if content.any() else content
