"""What a preset means for the world, torch-free: its config, the view's shape, training goals.

The env worker and the replay need only these; keeping them out of `runner` (which imports
torch) saves those services torch's import time and memory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mapf.learn.presets import TrainConfig
from mapf.world.grid import GridWorld, Observation, WorldConfig, n_channels, n_features
from mapf.world.patterns import enclosed_pattern, random_pattern
from mapf.world.teams import split_among_teams, team_counts


def world_config(cfg: TrainConfig, max_steps: int | None = None) -> WorldConfig:
    """The world a preset trains in (one team)."""
    return WorldConfig(
        k=cfg.k, n_teams=cfg.teams, max_steps=max_steps or cfg.max_steps, commit_on=cfg.commit_on,
        shallow_commit_penalty=cfg.shallow_commit_penalty,
        fill_order_penalty=cfg.fill_order_penalty, **view_fields(cfg),
    )


def view_fields(cfg: TrainConfig) -> dict[str, Any]:
    """The WorldConfig fields that shape what a preset's network sees: every world a θ⁻ of
    this preset acts in (training, evaluation, the probe) must be built with them."""
    return {"far_scales": cfg.far_scales, "committed_as_wall": cfg.committed_as_wall,
            "far_depth": cfg.far_depth, "staged_goals": cfg.staged_goals,
            "far_pending": cfg.far_pending, "route_view": cfg.route_view}


def feature_count(cfg: TrainConfig) -> int:
    """Length of one observation's feature vector (the far view's densities included)."""
    return n_features(world_config(cfg))


def spatial_shape(cfg: TrainConfig) -> tuple[int, int, int, int]:
    """One observation's view: (frames t−1 and t, channels for the run's teams, 2k+1, 2k+1)."""
    side = 2 * cfg.k + 1
    return (2, n_channels(cfg.teams), side, side)


@dataclass(frozen=True)
class EpisodeLayout:
    """One training episode's draw: the goals, how many bodies, how many steps."""

    goals: np.ndarray  # bool (side, side); int64 goal teams (-1 none) with several teams
    n_agents: int | tuple[int, ...]  # one count per team with several teams
    max_steps: int


def sample_training_episode(cfg: TrainConfig, rng: np.random.Generator) -> EpisodeLayout:
    """Domain randomisation: a fresh grid size, pattern, body count and length every episode."""
    size = int(rng.integers(cfg.size_min, cfg.size_max + 1))
    canvas = _canvas_side(size, cfg.pattern_extent_min, rng)
    lo, hi = cfg.goals_min, min(cfg.goals_max, max(1, canvas * canvas // 2))
    if cfg.density_max is not None:
        density = rng.uniform(cfg.density_min, cfg.density_max)
        lo = hi = int(np.clip(round(density * size * size), cfg.goals_min, hi))
    # The draw is made only when the setting is on: runs without it keep their random streams.
    if cfg.enclosure_fraction > 0 and rng.random() < cfg.enclosure_fraction:
        span = None if cfg.enclosure_span is None else rng.uniform(*cfg.enclosure_span)
        drawn = enclosed_pattern(rng, canvas, canvas, hi, min(lo, hi), span=span)
    else:
        drawn = random_pattern(rng, canvas, canvas, hi, min(lo, hi), inner_goals=cfg.inner_goals)
    goals = centred_in(drawn, size)
    n_goals = int(goals.sum())
    low, high = cfg.extra_agents_min, cfg.extra_agents_max
    extra = rng.uniform(low, high) if high > low else low
    n_agents = min(int(round(n_goals * (1.0 + extra))), size * size)
    steps = max(cfg.max_steps, int(round(cfg.steps_per_side * size)))
    if cfg.teams == 1:  # no draw: one-team runs keep their random streams
        return EpisodeLayout(goals=goals, n_agents=max(n_agents, 1), max_steps=steps)
    goal_team = split_among_teams(goals, cfg.teams, float(rng.uniform(0, 2 * np.pi)))
    return EpisodeLayout(goals=goal_team, n_agents=team_counts(goal_team, cfg.teams, n_agents),
                         max_steps=steps)


def _canvas_side(size: int, extent_min: float, rng: np.random.Generator) -> int:
    """Side of the square the pattern is drawn on: size × U(extent_min, 1), at least 4 cells."""
    if extent_min >= 1.0:
        return size  # no draw: runs without the setting keep their random streams
    return int(np.clip(round(size * rng.uniform(extent_min, 1.0)), min(4, size), size))


def centred_in(pattern: np.ndarray, size: int) -> np.ndarray:
    """Bool (size, size) with the square `pattern` in its middle (as the test shapes' frame)."""
    out = np.zeros((size, size), dtype=bool)
    top = (size - pattern.shape[0]) // 2
    left = (size - pattern.shape[1]) // 2
    out[top:top + pattern.shape[0], left:left + pattern.shape[1]] = pattern
    return out


def reset_training_episode(
    world: GridWorld, cfg: TrainConfig, rng: np.random.Generator
) -> Observation:
    """Start `world` on a fresh training draw (the in-process runner and the env worker alike)."""
    layout = sample_training_episode(cfg, rng)
    return world.reset(layout.goals, n_agents=layout.n_agents, max_steps=layout.max_steps)
