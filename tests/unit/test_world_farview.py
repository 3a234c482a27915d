"""The far view: block densities against a brute-force count, and its place in the observation."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.learn.presets import TrainConfig
from mapf.learn.world_setup import feature_count
from mapf.world.farview import PER_SCALE, far_view, summed_area
from mapf.world.grid import N_FEATURES, GridWorld, WorldConfig, n_features


def _brute(mask: np.ndarray, r: int, c: int, s: int) -> np.ndarray:
    """float (9,): √(count / s²) of `mask` in the 3×3 blocks of side s centred on (r, c)."""
    h, w = mask.shape
    out = []
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            total = 0
            for dr in range(-(s // 2), s // 2 + 1):
                for dc in range(-(s // 2), s // 2 + 1):
                    rr, cc = r + i * s + dr, c + j * s + dc
                    if 0 <= rr < h and 0 <= cc < w:
                        total += int(mask[rr, cc])
            out.append(np.sqrt(total / (s * s)))
    return np.array(out)


def test_block_densities_match_a_brute_force_count() -> None:
    rng = np.random.default_rng(3)
    goals = rng.random((23, 31)) < 0.2
    agents = rng.random((23, 31)) < 0.1
    rows = np.array([0, 11, 22, 5, 17])
    cols = np.array([0, 15, 30, 29, 2])
    scales = (3, 7)
    got = far_view(scales, summed_area(goals), summed_area(agents), rows, cols)
    assert got.shape == (5, 2 * PER_SCALE) and got.dtype == np.float32
    for a in range(5):
        for i, s in enumerate(scales):
            base = i * PER_SCALE
            np.testing.assert_allclose(got[a, base:base + 9], _brute(goals, rows[a], cols[a], s),
                                       atol=1e-6)
            np.testing.assert_allclose(got[a, base + 9:base + 18],
                                       _brute(agents, rows[a], cols[a], s), atol=1e-6)


def test_world_appends_the_far_view_and_it_follows_the_team() -> None:
    goals = np.zeros((30, 30), dtype=bool)
    goals[2:5, 20:28] = True  # 24 goals up and to the right of the agents below
    world = GridWorld(WorldConfig(k=1, far_scales=(9,)), seed=0)
    positions = np.array([[15, 15], [15, 16]])
    obs = world.reset(goals, n_agents=2, positions=positions)
    assert world.obs_dim == 2 * 3 * 3 * 3 + N_FEATURES + PER_SCALE
    assert obs.features.shape == (2, n_features(world.config))
    far = obs.features[:, N_FEATURES:]
    # Block (-1, +1) of side 9 around (15, 15) spans rows 2–10, cols 20–28: every goal but none
    # below it; the middle agent block holds both agents.
    assert far[0, 2] == pytest.approx(np.sqrt(24 / 81))
    assert far[0, [0, 1, 3, 4, 5, 6, 7, 8]].max() == 0
    assert far[0, 9 + 4] == pytest.approx(np.sqrt(2 / 81))
    # A committed agent leaves the agent count; a covered goal leaves the goal count.
    world.reset(goals, n_agents=2, positions=np.array([[2, 20], [15, 15]]))
    step = world.step(np.array([0, 0]))
    assert step.committed[0]
    far = step.obs.features[:, N_FEATURES:]
    assert far[1, 9 + 4] == pytest.approx(np.sqrt(1 / 81))
    assert far[1, 2] == pytest.approx(np.sqrt(23 / 81))


def test_far_view_is_off_by_default_and_validated() -> None:
    assert WorldConfig().far_scales == () and TrainConfig().far_scales == ()
    assert feature_count(TrainConfig()) == N_FEATURES
    assert feature_count(TrainConfig(far_scales=(11, 33))) == N_FEATURES + 2 * PER_SCALE
    with pytest.raises(ValueError, match="odd"):
        WorldConfig(far_scales=(4,))
    with pytest.raises(ValueError, match="odd"):
        TrainConfig(far_scales=(0,))


def test_depth_view_reads_the_goals_inside_a_ring_as_deeper() -> None:
    goals = np.zeros((30, 30), dtype=bool)
    goals[5, 5:25] = goals[24, 5:25] = goals[5:25, 5] = goals[5:25, 24] = True  # the ring
    goals[12:18, 12:18] = True  # goals inside it
    w = GridWorld(WorldConfig(k=1, far_scales=(5,), far_depth=True), seed=0)
    obs = w.reset(goals, n_agents=2, positions=np.array([[5, 15], [1, 15]]))
    depth = obs.features[:, N_FEATURES + 18:].reshape(2, 3, 3)  # after 9 goal + 9 agent blocks
    on_ring, outside = depth
    assert on_ring[2, 1] > 0.9  # below: the inner goals, 7 steps deeper than the ring
    assert on_ring[1, 1] == 0 and on_ring[0].tolist() == [0, 0, 0]  # the ring itself; nothing
    assert 0 < outside[2, 1] < 1  # from outside, the ring below reads one step deeper
    w2 = GridWorld(WorldConfig(k=1, far_scales=(5,)), seed=0)
    assert w2.reset(goals, n_agents=2).features.shape[1] == N_FEATURES + 18  # off: no columns


def test_depth_view_needs_the_far_view() -> None:
    with pytest.raises(ValueError, match="far_depth needs far_scales"):
        WorldConfig(far_depth=True)
