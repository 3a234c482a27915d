"""Domain-randomised training patterns: variety, goal-count bounds, kinds, placement."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import mapf.world.patterns as patterns
from mapf.world.patterns import pattern_kinds, random_pattern, random_pattern_of_kind


def _neighbour_fraction(m: np.ndarray) -> float:
    """Fraction of goal cells with a 4-neighbour goal: ~0 for scattered points, ~1 for blobs."""
    p = np.pad(m, 1)
    nb = p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:]
    return float((m & nb).sum() / m.sum())


def test_kinds() -> None:
    assert set(pattern_kinds()) >= {"points", "strokes", "blobs", "glyphs", "mixture"}


def test_varies_between_seeds_and_repeats_within_one() -> None:
    masks = [random_pattern(np.random.default_rng(s), 24, 24, 80) for s in range(12)]
    assert len({m.tobytes() for m in masks}) == 12
    again = random_pattern(np.random.default_rng(3), 24, 24, 80)
    assert np.array_equal(again, masks[3])
    rng = np.random.default_rng(0)  # one generator, successive episodes differ too
    assert not np.array_equal(random_pattern(rng, 24, 24, 80), random_pattern(rng, 24, 24, 80))


def test_goal_count_bounds_over_many_seeds_and_sizes() -> None:
    rng = np.random.default_rng(123)
    for i in range(300):
        h, w = int(rng.integers(4, 49)), int(rng.integers(4, 49))
        lo = int(rng.integers(1, 30))
        hi = lo + int(rng.integers(0, 120))
        kind = pattern_kinds()[i % len(pattern_kinds())]
        m = random_pattern_of_kind(rng, kind, h, w, hi, lo)
        assert m.shape == (h, w) and m.dtype == bool
        assert min(lo, h * w) <= m.sum() <= min(hi, h * w), (kind, h, w, lo, hi)


def test_exact_and_tiny_budgets() -> None:
    for s in range(30):
        rng = np.random.default_rng(s)
        assert random_pattern(rng, 16, 16, 1).sum() == 1  # never 0 goals
        assert random_pattern(rng, 20, 20, 50, 50).sum() == 50
        assert random_pattern(rng, 3, 3, 100).sum() <= 9


def test_all_kinds_are_drawn(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[str] = []
    real = patterns.random_pattern_of_kind

    def spy(rng: np.random.Generator, kind: str, *args: Any) -> np.ndarray:
        seen.append(kind)
        return real(rng, kind, *args)

    monkeypatch.setattr(patterns, "random_pattern_of_kind", spy)
    rng = np.random.default_rng(7)
    for _ in range(60):
        patterns.random_pattern(rng, 24, 24, 60)
    assert set(seen) == set(pattern_kinds())


def test_kinds_look_different() -> None:
    def mean_nb(kind: str) -> float:
        rng = np.random.default_rng(5)
        masks = [random_pattern_of_kind(rng, kind, 32, 32, 150, 60) for _ in range(25)]
        return float(np.mean([_neighbour_fraction(m) for m in masks]))

    points, strokes, blobs = mean_nb("points"), mean_nb("strokes"), mean_nb("blobs")
    assert points < 0.6 < strokes
    assert points < blobs


def test_held_out_seed_gives_new_patterns_of_the_kind() -> None:
    def draw(seed: int) -> bytes:
        return random_pattern_of_kind(np.random.default_rng(seed), "glyphs", 24, 24, 80).tobytes()

    train = {draw(s) for s in range(20)}
    held = {draw(10_000 + s) for s in range(20)}
    assert not train & held


def test_patterns_are_placed_anywhere() -> None:
    rng = np.random.default_rng(11)
    centroids = np.array([np.argwhere(random_pattern(rng, 40, 40, 30, 5)).mean(axis=0)
                          for _ in range(80)])
    assert (centroids < 12).any(axis=0).all() and (centroids > 28).any(axis=0).all()


def test_bad_arguments() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="kind"):
        random_pattern_of_kind(rng, "spirals", 10, 10, 5)
    with pytest.raises(ValueError):
        random_pattern(rng, 10, 10, 5, min_goals=0)
    with pytest.raises(ValueError):
        random_pattern(rng, 10, 10, 5, min_goals=6)


def _sealed_goals(m: np.ndarray) -> int:
    """Goals with no 4-neighbour in the outside region (the inside of blobs, inner layers)."""
    outside = np.pad(patterns._outside(m), 1)
    touches = outside[:-2, 1:-1] | outside[2:, 1:-1] | outside[1:-1, :-2] | outside[1:-1, 2:]
    return int((m & ~touches).sum())


def test_inner_goals_keep_the_middle_of_blobs_and_inner_layers() -> None:
    # Outlines only by default; with inner_goals the same draws keep goals behind other goals.
    plain = [random_pattern_of_kind(np.random.default_rng(s), "blobs", 32, 32, 120, 60)
             for s in range(40)]
    inner = [random_pattern_of_kind(np.random.default_rng(s), "blobs", 32, 32, 120, 60,
                                    inner_goals=True) for s in range(40)]
    # (trimming to the budget can leave a stray one by default: a dropped cell splits the outside)
    assert sum(_sealed_goals(m) for m in plain) <= 10
    assert sum(_sealed_goals(m) for m in inner) >= 400
    assert sum(_sealed_goals(m) > 0 for m in inner) >= 30
    assert all(60 <= m.sum() <= 120 for m in inner)


def test_enclosures_hold_goals_behind_a_closed_outline() -> None:
    draws = [patterns.enclosed_pattern(np.random.default_rng(s), 40, 40, 150, 40)
             for s in range(40)]
    assert all(40 <= m.sum() <= 150 for m in draws)
    assert len({m.tobytes() for m in draws}) == 40
    # Most draws keep goals that no agent outside can reach without crossing other goals,
    # and on average a third of their goals lie there.
    enclosed = [_sealed_goals(m) for m in draws]
    assert sum(e > 0 for e in enclosed) >= 32
    assert sum(enclosed) >= 0.3 * sum(int(m.sum()) for m in draws)
    again = patterns.enclosed_pattern(np.random.default_rng(7), 40, 40, 150, 40)
    assert np.array_equal(again, draws[7])


def test_enclosure_fraction_draws_enclosures_for_training() -> None:
    from mapf.learn.presets import get_preset
    from mapf.learn.world_setup import sample_training_episode

    plain = get_preset("small").model_copy(update={"enclosure_fraction": 0.0,
                                                   "inner_goals": False})
    mixed = plain.model_copy(update={"enclosure_fraction": 0.5})
    def share(cfg: Any) -> float:
        rng = np.random.default_rng(0)
        draws = [sample_training_episode(cfg, rng).goals for _ in range(60)]
        return float(np.mean([_sealed_goals(m) > 0 for m in draws]))
    assert share(plain) < 0.15
    assert share(mixed) > 0.35


def test_spanning_enclosures_reach_across_the_grid_and_hold_more_inside() -> None:
    from scipy import ndimage

    for seed in range(20):
        m = patterns.enclosed_pattern(np.random.default_rng(seed), 44, 44, 50, 10, span=0.7)
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        # The outline spans about 0.7 of the side (an ellipse's short axis is ≥ 0.6 of it).
        assert max(rows[-1] - rows[0], cols[-1] - cols[0]) >= 0.6 * 44
        inside = ndimage.binary_fill_holes(m) & ~m
        assert inside.sum() >= 100  # closed: a hole holds the outline's free inside
        # The count follows the outline and its filling, not the budget of 50.
        assert m.sum() > 50
        assert _sealed_goals(m) > 0
    with pytest.raises(ValueError, match="span"):
        patterns.enclosed_pattern(np.random.default_rng(0), 20, 20, 10, span=1.5)
