"""Replay checkpoints: table file + DONE.json naming it (with seq baselines), both atomic."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from mapf.learn.rate_limit import SampleToInsertRatio
from mapf.learn.replay import ReplayTable
from mapf.rundir import write_json_atomic

DONE = "DONE.json"


@dataclass
class Restored:
    table: ReplayTable
    seq_state: list[list[str | int]]
    path: Path


def save(directory: Path, table: ReplayTable, seq_state: list[list[str | int]]) -> Path:
    """Write a new table file, then DONE.json pointing at it, then drop older table files.

    A crash at any point leaves DONE.json naming a complete file: the table file is atomic
    (ReplayTable.save) and only becomes the checkpoint when the marker is replaced.
    """
    directory.mkdir(parents=True, exist_ok=True)
    name = f"replay-{table.inserts:012d}-{time.time_ns()}.npz"
    table.save(directory / name)
    write_json_atomic(directory / DONE, {
        "file": name, "inserts": table.inserts, "size": table.size,
        "seq": seq_state, "saved_at": time.time(),
    })
    for old in directory.glob("replay-*.npz"):
        if old.name != name:
            old.unlink(missing_ok=True)
    return directory / name


def restore(directory: Path, limiter: SampleToInsertRatio | None) -> Restored | None:
    """The last complete checkpoint in `directory`, or None if there is none.

    Raises ValueError if the marker exists but its table is missing or does not match it.
    """
    marker = directory / DONE
    if not marker.is_file():
        return None
    meta = json.loads(marker.read_text())
    path = directory / str(meta["file"])
    table = ReplayTable.load(path, limiter=limiter)
    if table.inserts != int(meta["inserts"]):
        raise ValueError(f"{path}: {table.inserts} inserts, marker says {meta['inserts']}")
    return Restored(table, list(meta.get("seq", [])), path)
