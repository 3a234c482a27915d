"""What a preset means for the world, torch-free: its config, the view's shape, training goals.

The env worker and the replay need only these; keeping them out of `runner` (which imports
torch) saves those services torch's import time and memory.
"""

from __future__ import annotations

import numpy as np

from mapf.learn.presets import TrainConfig
from mapf.world.grid import WorldConfig, n_channels
from mapf.world.patterns import random_pattern


def world_config(cfg: TrainConfig, max_steps: int | None = None) -> WorldConfig:
    """The world a preset trains in (one team)."""
    return WorldConfig(k=cfg.k, n_teams=1, max_steps=max_steps or cfg.max_steps)


def spatial_shape(cfg: TrainConfig) -> tuple[int, int, int, int]:
    """One observation's view: (frames t−1 and t, channels of one team, 2k+1, 2k+1)."""
    side = 2 * cfg.k + 1
    return (2, n_channels(1), side, side)


def sample_training_goals(cfg: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """Domain randomisation: a fresh grid size and random pattern every episode."""
    size = int(rng.integers(cfg.size_min, cfg.size_max + 1))
    return random_pattern(rng, size, size, cfg.goals_max, cfg.goals_min)
