"""The MAPF grid world: vectorised simultaneous-move gridworld and its PettingZoo adapter."""

from __future__ import annotations

from typing import Any

from mapf.world.grid import (
    ACTION_DELTAS,
    DOWN,
    LEFT,
    N_ACTIONS,
    N_FEATURES,
    RIGHT,
    STAY,
    UP,
    GridWorld,
    Observation,
    StepResult,
    WorldConfig,
    n_channels,
    n_features,
)

__all__ = [
    "ACTION_DELTAS",
    "DOWN",
    "LEFT",
    "N_ACTIONS",
    "N_FEATURES",
    "RIGHT",
    "STAY",
    "UP",
    "GridWorld",
    "MapfParallelEnv",
    "Observation",
    "StepResult",
    "WorldConfig",
    "n_channels",
    "n_features",
]


def __getattr__(name: str) -> Any:
    # PettingZoo/gymnasium load only when the adapter is asked for: the core world needs numpy only.
    if name == "MapfParallelEnv":
        from mapf.world.pettingzoo_env import MapfParallelEnv

        return MapfParallelEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
