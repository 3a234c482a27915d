"""The services' resume state (MAPF_STATE_DIR): one file per service, named and written here."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mapf.atomic import write_atomic
from mapf.rundir import write_json_atomic

# Where `mapf up` keeps them: beside the replay's checkpoint (RUN/checkpoint/replay).
SERVICES_DIR = "services"
FORMAT = 1  # bumped when a file's contents change meaning


def env_state_path(state_dir: Path, env_id: str) -> Path:
    """An env worker's state, by env id: the env's keys and its rng seed hang on it too."""
    return Path(state_dir) / f"env-{env_id}.json"


def agent_state_path(state_dir: Path, service_id: str) -> Path:
    """An agent worker's state, by service id (stable under `mapf up`: agent_worker-<i>)."""
    return Path(state_dir) / f"agent-{service_id}.pt"


def target_state_path(state_dir: Path, team: str) -> Path:
    """The averager's θ⁻, by team: one θ⁻ per team, whatever the averager's id."""
    return Path(state_dir) / f"target-{team}.pt"


def spec_dict(spec: Any) -> dict[str, Any]:
    """A network shape (NetSpec or WireSpec) as a state file records it, to compare on restore."""
    return {"obs_dim": int(spec.obs_dim), "n_actions": int(spec.n_actions),
            "hidden": [int(h) for h in spec.hidden]}


def save_torch_atomic(path: Path, obj: Any) -> None:
    """torch.save through a unique temp file in the same directory, fsync and a rename."""
    import torch  # here: the env worker uses this module without torch

    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda fh: torch.save(obj, fh))


def load_torch(path: Path) -> dict[str, Any]:
    """A state file written by save_torch_atomic (tensors on the CPU)."""
    import torch

    data = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a state file of this version (format {FORMAT})")
    return data


def save_json_state(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, {"format": FORMAT, **data})


def load_json_state(path: Path) -> dict[str, Any]:
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a state file of this version (format {FORMAT})")
    return data


def has_state(state_dir: Path) -> bool:
    """Whether any service has left state there (a run that a fresh start would overwrite)."""
    d = Path(state_dir)
    return d.is_dir() and any(
        p.name.startswith(("env-", "agent-", "target-")) and p.suffix in (".json", ".pt")
        for p in d.iterdir()
    )


@dataclass(frozen=True)
class RunState:
    """What the state files say about where a run stopped (for `mapf up --resume`)."""

    episodes: int  # summed over the env workers
    env_steps: int
    target_version: int  # -1: no θ⁻ file
    files: int


def read_run_state(state_dir: Path) -> RunState:
    d = Path(state_dir)
    envs = [load_json_state(p) for p in sorted(d.glob("env-*.json"))]
    targets = sorted(d.glob("target-*.pt"))
    version = max((int(load_torch(p)["version"]) for p in targets), default=-1)
    agents = list(d.glob("agent-*.pt"))
    return RunState(
        episodes=sum(int(e["episode"]) for e in envs),
        env_steps=sum(int(e["global_step"]) for e in envs),
        target_version=version, files=len(envs) + len(targets) + len(agents),
    )
