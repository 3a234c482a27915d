"""MADDPG's transitions: each acting body's with those of its M nearest teammates, and a ring."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from mapf.atomic import write_atomic
from mapf.learn.inputs import pack_spatial, packed_nbytes, unpack_spatial


def nearest_teammates(positions: np.ndarray, m: int) -> np.ndarray:
    """int64 (n, m): each body's m nearest other bodies by grid (L1) distance, nearest first,
    ties by index; -1 where the team has fewer than m others."""
    n = positions.shape[0]
    out = np.full((n, m), -1, dtype=np.int64)
    k = min(m, n - 1)
    if k <= 0:
        return out
    dist = np.abs(positions[:, None, :] - positions[None, :, :]).sum(-1).astype(np.float64)
    dist += np.arange(n)[None, :] * 1e-6  # ties by index, so the choice is deterministic
    np.fill_diagonal(dist, np.inf)
    part = np.argpartition(dist, k - 1, axis=1)[:, :k]
    order = np.take_along_axis(dist, part, 1).argsort(1)
    out[:, :k] = np.take_along_axis(part, order, 1)
    return out


@dataclass
class JointBatch:
    """n transitions of an acting body (row 0 of each group) and its M neighbours (rows 1…M):
    spatial (n, 1+M, *view), features (n, 1+M, F), actions (n, 1+M), slots (n, 1+M) that drove
    each, present (n, 1+M) false for a missing neighbour (its rows are zeros); then reward and
    done of the acting body, and s′ for all 1+M."""

    spatial: np.ndarray
    features: np.ndarray
    actions: np.ndarray
    slots: np.ndarray
    present: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    next_spatial: np.ndarray
    next_features: np.ndarray

    def __len__(self) -> int:
        return int(self.rewards.shape[0])


def joint_batch(
    acting: np.ndarray, neighbours: np.ndarray, obs: tuple[np.ndarray, np.ndarray],
    next_obs: tuple[np.ndarray, np.ndarray], actions: np.ndarray, slots: np.ndarray,
    rewards: np.ndarray, dones: np.ndarray,
) -> JointBatch:
    """The joint transitions of bodies `acting`, from arrays indexed by body: `neighbours`
    (n, M) from `nearest_teammates`, obs and next_obs (spatial, features) of every body,
    every body's action (a committed one's is STAY) and slot."""
    group = np.concatenate([acting[:, None], neighbours[acting]], axis=1)  # (a, 1+M)
    present = group >= 0
    idx = np.where(present, group, 0)

    def take(a: np.ndarray) -> np.ndarray:
        got = a[idx]
        got[~present] = 0
        return got

    return JointBatch(
        spatial=take(obs[0]), features=take(obs[1]), actions=take(actions),
        slots=take(slots), present=present, rewards=rewards[acting].astype(np.float32),
        dones=dones[acting].astype(bool), next_spatial=take(next_obs[0]),
        next_features=take(next_obs[1]))


class JointReplay:
    """FIFO ring of joint transitions, views bit-packed; uniform sampling with replacement."""

    def __init__(self, capacity: int, spatial_shape: Sequence[int], n_features: int, m: int,
                 seed: int = 0) -> None:
        self.capacity, self.m = int(capacity), int(m)
        self.spatial_shape = tuple(spatial_shape)
        g, nb, f = 1 + m, packed_nbytes(spatial_shape), n_features
        self._data: dict[str, np.ndarray] = {
            "spatial": np.zeros((capacity, g, nb), np.uint8),
            "features": np.zeros((capacity, g, f), np.float32),
            "actions": np.zeros((capacity, g), np.int64),
            "slots": np.zeros((capacity, g), np.int64),
            "present": np.zeros((capacity, g), np.bool_),
            "rewards": np.zeros(capacity, np.float32),
            "dones": np.zeros(capacity, np.bool_),
            "next_spatial": np.zeros((capacity, g, nb), np.uint8),
            "next_features": np.zeros((capacity, g, f), np.float32),
        }
        self.rng = np.random.default_rng(seed)
        self.size = self.pos = 0

    def insert(self, batch: JointBatch) -> None:
        n = len(batch)
        if n > self.capacity:  # keep the newest
            batch = JointBatch(**{f.name: getattr(batch, f.name)[-self.capacity:]
                                  for f in fields(batch)})
            n = self.capacity
        at = (self.pos + np.arange(n)) % self.capacity
        for f in fields(batch):
            value = getattr(batch, f.name)
            if f.name in ("spatial", "next_spatial"):
                value = pack_spatial(value.reshape(n * (1 + self.m), -1)).reshape(n, 1 + self.m, -1)
            self._data[f.name][at] = value
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, n: int) -> JointBatch:
        at = self.rng.integers(0, self.size, n)
        got = {name: a[at] for name, a in self._data.items()}
        for name in ("spatial", "next_spatial"):
            packed = got[name].reshape(n * (1 + self.m), -1)
            got[name] = unpack_spatial(packed, self.spatial_shape).reshape(
                n, 1 + self.m, *self.spatial_shape)
        return JointBatch(**got)

    def save(self, path: Path) -> None:
        """Checkpoint: the filled rows, the write position and the sampling rng."""
        meta = {"capacity": self.capacity, "m": self.m, "spatial_shape": self.spatial_shape,
                "n_features": self._data["features"].shape[2], "size": self.size,
                "pos": self.pos, "rng": self.rng.bit_generator.state}
        arrays = {name: a[: self.size] for name, a in self._data.items()}
        savez: Any = np.savez  # numpy's stubs mistype **arrays as allow_pickle
        write_atomic(Path(path), lambda fh: savez(fh, meta=np.array(json.dumps(meta)), **arrays))

    @classmethod
    def load(cls, path: Path) -> JointReplay:
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            replay = cls(meta["capacity"], meta["spatial_shape"], meta["n_features"], meta["m"])
            for name, a in replay._data.items():
                a[: meta["size"]] = z[name]
        replay.size, replay.pos = int(meta["size"]), int(meta["pos"])
        replay.rng.bit_generator.state = meta["rng"]
        return replay
