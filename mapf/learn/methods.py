"""What learns under each method (MAPF-DQN and its baselines) and the replay it learns from."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from mapf.learn.central import CentralTeam
from mapf.learn.ensemble import NetSpec
from mapf.learn.evaluate import Network
from mapf.learn.maddpg import MaddpgTeam
from mapf.learn.maddpg_data import JointReplay
from mapf.learn.presets import TrainConfig
from mapf.learn.replay import ReplayTable
from mapf.learn.slot_replay import SlotReplay
from mapf.learn.team import SlotTeam
from mapf.learn.world_setup import feature_count, spatial_shape

# MADDPG's joint transitions hold 1 + M views each: its ring is capped so that it stays
# ~0.1 GB at the small preset's view (docs/assumptions.md).
JOINT_CAPACITY = 50_000


class Team(Protocol):
    """The runner's view of a team: act, learn, refresh targets, hand out its network."""

    target_version: int
    device: torch.device

    @property
    def n_slots(self) -> int: ...
    @property
    def batch_transitions(self) -> int: ...
    def act(self, slots: np.ndarray, spatial: np.ndarray, features: np.ndarray, eps: float,
            rng: np.random.Generator) -> np.ndarray: ...
    def train(self, batch: Any) -> dict[str, float]: ...
    def average_target(self, version: int) -> None: ...
    def network(self) -> Network: ...
    def target_flat(self) -> torch.Tensor: ...
    def state_dict(self) -> dict[str, Any]: ...
    def load_state_dict(self, state: dict[str, Any]) -> None: ...


Replay = ReplayTable | SlotReplay | JointReplay


def make_team(cfg: TrainConfig, spec: NetSpec, device: str = "cpu") -> Team:
    """What learns for the team under `cfg.method`."""
    if cfg.method == "centralised":
        return CentralTeam(cfg, spec, device=device)
    if cfg.method == "maddpg":
        return MaddpgTeam(cfg, spec, device=device)
    return SlotTeam(cfg, spec, cfg.slots, device=device)


def make_replay(cfg: TrainConfig) -> Replay:
    """The team's central replay, one table per slot (`cfg.slot_replays`), or MADDPG's ring of
    joint transitions."""
    shape, features = spatial_shape(cfg), feature_count(cfg)
    if cfg.method == "maddpg":
        return JointReplay(min(cfg.replay_capacity, JOINT_CAPACITY), shape, features,
                           cfg.maddpg_neighbours, seed=cfg.seed)
    if cfg.slot_replays:
        return SlotReplay(cfg.slots, cfg.replay_capacity, shape, features, seed=cfg.seed)
    return ReplayTable(cfg.replay_capacity, shape, features, seed=cfg.seed)


def load_replay(cfg: TrainConfig, path: Path) -> Replay:
    """The replay a checkpoint saved at `path` (whichever kind `cfg` uses)."""
    if cfg.method == "maddpg":
        return JointReplay.load(path)
    if cfg.slot_replays:
        return SlotReplay.load(path, cfg.slots)
    return ReplayTable.load(path)
