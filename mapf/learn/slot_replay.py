"""One replay table per slot: the ablation without the paper's central replay memory."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path

import numpy as np

from mapf.learn.replay import ReplayTable, TransitionBatch


def select(batch: TransitionBatch, rows: np.ndarray) -> TransitionBatch:
    """The transitions of `batch` at `rows` (indices or a mask), in order."""
    return TransitionBatch(**{f.name: getattr(batch, f.name)[rows] for f in fields(batch)})


class SlotReplay:
    """S tables of capacity ⌈capacity / S⌉: slot s learns only from the bodies it drove.

    `sample(S·B)` draws B from every table, slot-major (the rows `SlotBatch` gives slot s),
    and `size` is S × the smallest table, so the replay gate opens once every slot has its
    share of `min_replay`."""

    def __init__(
        self, n_slots: int, capacity: int, spatial_shape: Sequence[int], n_features: int,
        seed: int = 0,
    ) -> None:
        per = -(-capacity // n_slots)
        self.tables = [ReplayTable(per, spatial_shape, n_features, seed=seed + s)
                       for s in range(n_slots)]

    @property
    def size(self) -> int:
        return len(self.tables) * min(t.size for t in self.tables)

    def insert(self, batch: TransitionBatch, slots: np.ndarray) -> None:
        """Each transition into the table of the slot that acted (`slots`, one per row)."""
        for s, table in enumerate(self.tables):  # a loop over slots, vectorised over bodies
            rows = np.flatnonzero(slots == s)
            if rows.size:
                table.insert(select(batch, rows))

    def sample(self, n: int) -> TransitionBatch:
        if n % len(self.tables):
            raise ValueError(f"{n} transitions do not split evenly into {len(self.tables)} slots")
        per = n // len(self.tables)
        return TransitionBatch.concat([t.sample(per) for t in self.tables])

    def save(self, path: Path) -> None:
        """One file per slot: `path` with `.slot<S>` before its suffix."""
        for s, table in enumerate(self.tables):
            table.save(_slot_path(path, s))

    @classmethod
    def load(cls, path: Path, n_slots: int) -> SlotReplay:
        replay = cls.__new__(cls)
        replay.tables = [ReplayTable.load(_slot_path(path, s)) for s in range(n_slots)]
        return replay


def _slot_path(path: Path, slot: int) -> Path:
    path = Path(path)
    return path.with_name(f"{path.stem}.slot{slot}{path.suffix}")
