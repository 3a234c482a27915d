"""Central replay memory: FIFO ring of bit-packed transitions, uniform sampling, rate limiter."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from mapf.atomic import write_atomic
from mapf.learn.inputs import pack_spatial, packed_nbytes, unpack_spatial
from mapf.learn.rate_limit import SampleToInsertRatio

_FORMAT = "mapf-replay-v1"


def _concat_fields(cls: type, batches: Sequence[Any]) -> dict[str, np.ndarray]:
    """Each dataclass field of `batches`, concatenated in order (for `cls(**…)`)."""
    if not batches:
        raise ValueError(f"{cls.__name__}.concat: no batches")
    return {f.name: np.concatenate([getattr(b, f.name) for b in batches]) for f in fields(cls)}


@dataclass
class TransitionBatch:
    """n transitions (s, a, r, s′, done); spatial arrays are bool (n, *spatial_shape)."""

    spatial: np.ndarray  # bool (n, 2, C, V, V)
    features: np.ndarray  # float32 (n, F)
    actions: np.ndarray  # int64 (n,)
    rewards: np.ndarray  # float32 (n,)
    next_spatial: np.ndarray  # bool (n, 2, C, V, V)
    next_features: np.ndarray  # float32 (n, F)
    dones: np.ndarray  # bool (n,): s′ is terminal for this agent (truncation is not)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @staticmethod
    def concat(batches: Sequence[TransitionBatch]) -> TransitionBatch:
        """One batch holding `batches` in order."""
        return TransitionBatch(**_concat_fields(TransitionBatch, batches))

    def pack(self) -> PackedBatch:
        """The same transitions with s and s′ bit-packed."""
        return PackedBatch(
            spatial=pack_spatial(self.spatial),
            features=np.ascontiguousarray(self.features, dtype=np.float32),
            actions=np.ascontiguousarray(self.actions, dtype=np.int64),
            rewards=np.ascontiguousarray(self.rewards, dtype=np.float32),
            next_spatial=pack_spatial(self.next_spatial),
            next_features=np.ascontiguousarray(self.next_features, dtype=np.float32),
            dones=np.ascontiguousarray(self.dones, dtype=np.bool_),
        )


@dataclass
class PackedBatch:
    """n transitions with s and s′ as uint8 (n, nbytes) from `pack_spatial`: the wire form."""

    spatial: np.ndarray
    features: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_spatial: np.ndarray
    next_features: np.ndarray
    dones: np.ndarray

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @staticmethod
    def concat(batches: Sequence[PackedBatch]) -> PackedBatch:
        """One batch holding `batches` in order."""
        return PackedBatch(**_concat_fields(PackedBatch, batches))

    def split(self, parts: int) -> list[PackedBatch]:
        """`parts` consecutive batches of equal size (views, no copy); len must divide evenly."""
        n = len(self)
        if parts < 1 or n % parts:
            raise ValueError(f"cannot split {n} transitions into {parts} equal parts")
        size = n // parts
        names = [f.name for f in fields(PackedBatch)]
        return [PackedBatch(**{k: getattr(self, k)[i * size:(i + 1) * size] for k in names})
                for i in range(parts)]

    def unpack(self, spatial_shape: Sequence[int]) -> TransitionBatch:
        """Bool spatial arrays of per-row `spatial_shape` again."""
        return TransitionBatch(
            spatial=unpack_spatial(self.spatial, spatial_shape),
            features=self.features,
            actions=self.actions,
            rewards=self.rewards,
            next_spatial=unpack_spatial(self.next_spatial, spatial_shape),
            next_features=self.next_features,
            dones=self.dones,
        )


_ARRAYS = ("spatial", "features", "actions", "rewards", "next_spatial", "next_features", "dones")


class ReplayTable:
    """FIFO ring of `capacity` transitions, s and s′ bit-packed; uniform sampling with replacement.

    Storage per transition is 2·⌈bits/8⌉ + 8·F + 13 bytes (1 M × (2·61 + 85) ≈ 0.2 GB at k=4,
    one team). Arrays come from np.zeros, so untouched capacity is not resident memory.
    """

    def __init__(
        self,
        capacity: int,
        spatial_shape: Sequence[int],
        n_features: int,
        seed: int = 0,
        limiter: SampleToInsertRatio | None = None,
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if limiter is not None and limiter.min_size_to_sample > capacity:
            raise ValueError(
                f"limiter.min_size_to_sample ({limiter.min_size_to_sample}) exceeds capacity "
                f"({capacity}): sampling could never start"
            )
        self.capacity = int(capacity)
        self.spatial_shape = tuple(int(s) for s in spatial_shape)
        self.n_features = int(n_features)
        self.nbytes = packed_nbytes(self.spatial_shape)
        self.limiter = limiter
        self.rng = np.random.default_rng(seed)
        c, f = self.capacity, self.n_features
        self._data: dict[str, np.ndarray] = {
            "spatial": np.zeros((c, self.nbytes), np.uint8),
            "features": np.zeros((c, f), np.float32),
            "actions": np.zeros(c, np.int64),
            "rewards": np.zeros(c, np.float32),
            "next_spatial": np.zeros((c, self.nbytes), np.uint8),
            "next_features": np.zeros((c, f), np.float32),
            "dones": np.zeros(c, np.bool_),
        }
        self.size = 0  # filled slots
        self.pos = 0  # next write index
        self.inserts = 0  # transitions ever inserted (including overwritten ones)
        self.samples = 0  # transitions ever sampled

    def __len__(self) -> int:
        return self.size

    # ---- limiter -------------------------------------------------------------------------
    def can_sample(self, n: int) -> bool:
        """Whether n transitions may be sampled now (non-empty, and the limiter allows it)."""
        if self.size == 0:
            return False
        if self.limiter is None:
            return True
        return self.limiter.can_sample(n, **self.counters())

    def can_insert(self, n: int) -> bool:
        """Whether the limiter allows inserting n transitions now."""
        if self.limiter is None:
            return True
        return self.limiter.can_insert(n, **self.counters())

    def counters(self) -> dict[str, int]:
        """size, inserts and samples (what the limiter and an `info` query need)."""
        return {"size": self.size, "inserts": self.inserts, "samples": self.samples}

    # ---- insert --------------------------------------------------------------------------
    def insert(self, batch: TransitionBatch) -> None:
        """Append `batch` (oldest overwritten first); a batch above capacity keeps its newest."""
        self.insert_packed(batch.pack())

    def insert_packed(self, batch: PackedBatch) -> None:
        """Append already-packed transitions (what the network service receives)."""
        n = len(batch)
        self._validate(batch, n)
        if n == 0:
            return
        keep = min(n, self.capacity)
        # Rows n-keep..n-1 land where they would have had every row been written in turn: at
        # most two slice copies (the ring wraps once), 2–3× faster than an index array.
        start = (self.pos + (n - keep)) % self.capacity
        first = min(keep, self.capacity - start)
        for name in _ARRAYS:
            src, dst = getattr(batch, name)[n - keep :], self._data[name]
            dst[start : start + first] = src[:first]
            if first < keep:
                dst[: keep - first] = src[first:]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)
        self.inserts += n

    def _validate(self, b: PackedBatch, n: int) -> None:
        expect = {
            "spatial": ((n, self.nbytes), np.uint8),
            "features": ((n, self.n_features), None),
            "actions": ((n,), None),
            "rewards": ((n,), None),
            "next_spatial": ((n, self.nbytes), np.uint8),
            "next_features": ((n, self.n_features), None),
            "dones": ((n,), None),
        }
        for name, (shape, dtype) in expect.items():
            a = getattr(b, name)
            if a.shape != shape:
                raise ValueError(f"insert: {name} has shape {a.shape}, expected {shape}")
            if dtype is not None and a.dtype != dtype:
                raise ValueError(f"insert: {name} has dtype {a.dtype}, expected {np.dtype(dtype)}")

    # ---- sample --------------------------------------------------------------------------
    def sample_packed(self, n: int) -> PackedBatch:
        """n transitions drawn uniformly with replacement, s and s′ still packed."""
        if self.size == 0:
            raise RuntimeError("ReplayTable.sample: the table is empty")
        if n < 1:
            raise ValueError(f"sample: n must be >= 1, got {n}")
        idx = self.rng.integers(0, self.size, size=n)
        self.samples += n
        # np.take along rows is ~4× faster than fancy indexing for these narrow rows.
        return PackedBatch(**{name: np.take(self._data[name], idx, axis=0) for name in _ARRAYS})

    def sample(self, n: int) -> TransitionBatch:
        """n transitions drawn uniformly with replacement."""
        return self.sample_packed(n).unpack(self.spatial_shape)

    # ---- checkpoint ----------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> None:
        """Atomic checkpoint: temp file in the same dir, fsync, os.replace; filled part only."""
        path = Path(path)
        meta: dict[str, Any] = {
            "format": _FORMAT,
            "capacity": self.capacity,
            "spatial_shape": list(self.spatial_shape),
            "n_features": self.n_features,
            "size": self.size,
            "pos": self.pos,
            "inserts": self.inserts,
            "samples": self.samples,
            "rng": self.rng.bit_generator.state,
            "limiter": None if self.limiter is None else self.limiter.to_dict(),
        }
        arrays = {name: self._data[name][: self.size] for name in _ARRAYS}
        savez: Any = np.savez  # numpy's stubs mistype **arrays as allow_pickle
        write_atomic(path, lambda fh: savez(fh, meta=np.array(json.dumps(meta)), **arrays))

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], limiter: SampleToInsertRatio | None = None
    ) -> ReplayTable:
        """Table restored from `save`: contents, counters, rng; limiter as saved unless given."""
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != _FORMAT:
                raise ValueError(f"{path}: not a replay checkpoint ({meta.get('format')!r})")
            if limiter is None and meta["limiter"] is not None:
                limiter = SampleToInsertRatio(**meta["limiter"])
            table = cls(
                meta["capacity"], meta["spatial_shape"], meta["n_features"], limiter=limiter
            )
            size = int(meta["size"])
            for name in _ARRAYS:
                a = z[name]
                if a.shape[0] != size:
                    raise ValueError(f"{path}: {name} has {a.shape[0]} rows, expected {size}")
                table._data[name][:size] = a
        table.size, table.pos = size, int(meta["pos"])
        table.inserts, table.samples = int(meta["inserts"]), int(meta["samples"])
        table.rng.bit_generator.state = meta["rng"]
        return table
