"""An agent worker's resume state: every slot's θ and optimizer state, θ⁻, its version, the rng."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mapf.learn.team import SlotTeam
from mapf.service_state import FORMAT, load_torch, save_torch_atomic, spec_dict


class StateMismatch(ValueError):
    """The state file belongs to a worker of another shape: restoring it would be wrong."""


@dataclass(frozen=True)
class Restored:
    last_round: int | None
    credit: float
    updates: int


def save(
    path: Path, team: SlotTeam, rng: np.random.Generator, *, worker: str, team_id: str,
    last_round: int | None, credit: float,
) -> None:
    """The whole worker, atomically (SlotTeam.state_dict: slots, Adam moments, θ⁻, counts)."""
    save_torch_atomic(path, {
        "format": FORMAT, "worker": worker, "team": team_id, "slots": team.n_slots,
        "spec": spec_dict(team.spec), "team_state": team.state_dict(),
        "rng": rng.bit_generator.state,
        "last_round": -1 if last_round is None else last_round, "credit": float(credit),
    })


def restore(path: Path, team: SlotTeam, rng: np.random.Generator, *, team_id: str) -> Restored:
    """Load `path` into `team` and `rng`; StateMismatch naming the file if the shapes differ."""
    data = load_torch(path)
    _check(path, data, team, team_id)
    state: dict[str, Any] = data["team_state"]
    team.load_state_dict(state)
    rng.bit_generator.state = data["rng"]
    last = int(data["last_round"])
    return Restored(None if last < 0 else last, float(data["credit"]),
                    int(state["learner"]["n_updates"]))


def _check(path: Path, data: dict[str, Any], team: SlotTeam, team_id: str) -> None:
    if int(data["slots"]) != team.n_slots:
        raise StateMismatch(
            f"{path}: saved by a worker with {data['slots']} slots, this one has "
            f"{team.n_slots} (MAPF_SLOTS); start it with {data['slots']} slots, or move the "
            "file away to start this worker afresh")
    if data["spec"] != spec_dict(team.spec):
        raise StateMismatch(
            f"{path}: saved for network {data['spec']}, the preset gives "
            f"{spec_dict(team.spec)}; same MAPF_PRESET and overrides, or move the file away")
    if data["team"] != team_id:
        raise StateMismatch(f"{path}: saved for team {data['team']!r}, this worker is in "
                            f"{team_id!r} (MAPF_TEAM)")
