"""`mapf up --resume RUN`: the run's own settings, its saved state, and where it stopped."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mapf.learn.presets import TrainConfig
from mapf.rundir import CHECKPOINT, METRICS, SETTINGS, load_settings
from mapf.service_state import SERVICES_DIR, has_state, read_run_state

REPLAY_DONE = "DONE.json"  # services/replay/checkpoint.py's marker of a complete checkpoint


def state_dir(out: Path) -> Path:
    """MAPF_STATE_DIR of the env workers, agent workers and averager of a `mapf up` run."""
    return Path(out).resolve() / CHECKPOINT / SERVICES_DIR


def replay_dir(out: Path, team: int = 0) -> Path:
    """A team's replay checkpoints (team 0's keeps the one-team name)."""
    return Path(out).resolve() / CHECKPOINT / f"replay{team or ''}"


def holds_state(run_dir: Path) -> bool:
    """Whether a service (or the replay) of an earlier run left state in `run_dir`."""
    return has_state(state_dir(run_dir)) or (replay_dir(run_dir) / REPLAY_DONE).is_file()


@dataclass(frozen=True)
class SavedRun:
    """What settings.json of an earlier `mapf up` fixes for its continuation."""

    cfg: TrainConfig
    run: str
    services: dict[str, str]  # service id → service


def load_up_run(run_dir: Path) -> SavedRun:
    """The settings of the `mapf up` run in `run_dir`; ValueError if it is not one."""
    path = Path(run_dir) / SETTINGS
    if not path.is_file():
        raise ValueError(f"--resume {run_dir}: not a run directory (no {SETTINGS})")
    data: dict[str, Any] = json.loads(path.read_text())
    if data.get("runner") != "up":
        hint = (" (continue `mapf train --local` runs with `mapf train --local --resume`)"
                if data.get("runner") == "local" else "")
        raise ValueError(f"--resume {run_dir}: not a `mapf up` run{hint}")
    if not holds_state(run_dir):
        raise ValueError(f"--resume {run_dir}: no saved state in {state_dir(run_dir)} (a run "
                         "from before `mapf up` kept any, or one that never started)")
    return SavedRun(load_settings(Path(run_dir)), str(data["run"]), dict(data["services"]))


def check_fresh(out: Path) -> None:
    """A new run must not quietly continue an older one's replay, slots and θ⁻."""
    if holds_state(out):
        raise ValueError(
            f"--out {out}: holds an earlier run's saved state ({Path(out) / CHECKPOINT}); "
            f"continue it with `mapf up --resume {out}`, or choose another --out")


def check_same_services(run_dir: Path, saved: dict[str, str], planned: dict[str, str]) -> None:
    """Each saved state file belongs to one service id: the resumed run must have the same."""
    if saved != planned:
        def ids(d: dict[str, str]) -> str:
            return ", ".join(sorted(d))

        raise ValueError(
            f"--resume {run_dir}: it ran {ids(saved)}; these options would start {ids(planned)} "
            "(give the same --agent-workers and --env-workers as the first run)")


@dataclass(frozen=True)
class Progress:
    """Where the run stopped, for the Monitor's numbering and rates and the resume line."""

    episodes: int
    env_steps: int
    updates: int
    target_version: int


def where_it_stopped(run_dir: Path) -> Progress:
    """The later of metrics.jsonl's last episode and the env workers' own counts (a metrics
    message lost before the stop leaves the file one short of what the env ran)."""
    last: dict[str, Any] = {}
    metrics = Path(run_dir) / METRICS
    if metrics.is_file():
        for line in metrics.read_text().splitlines():
            rec = json.loads(line) if line.strip() else {}
            if "env_episode" in rec:  # an episode line (zero-shot probe lines are not)
                last = rec
    state = read_run_state(state_dir(run_dir))
    return Progress(
        episodes=max(int(last.get("episode", 0)), state.episodes),
        env_steps=max(int(last.get("env_steps", 0)), state.env_steps),
        updates=int(last.get("updates", 0)), target_version=state.target_version,
    )
