"""The run directory: settings.json, metrics.jsonl, TensorBoard scalars, checkpoints, evaluation."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from mapf.atomic import write_atomic
from mapf.learn.presets import TrainConfig

SETTINGS = "settings.json"
METRICS = "metrics.jsonl"
CHECKPOINT = "checkpoint"

# CleanRL-style TensorBoard names for the per-episode metrics we log.
TB_NAMES = {
    "completion": "charts/completion",
    "success": "charts/success",
    "reward_per_agent": "charts/episodic_return",
    "steps": "charts/episodic_length",
    "epsilon": "charts/epsilon",
    "env_steps_per_s": "charts/SPS",
    "updates_per_s": "charts/updates_per_s",
    "loss": "losses/td_loss",
    "q_mean": "losses/q_values",
    "collisions": "charts/collisions",
}


def write_json_atomic(path: Path, data: Any) -> None:
    """JSON through a unique temp file, fsync and a rename: a crash never leaves half a file."""
    write_atomic(path, lambda fh: json.dump(data, fh, indent=2, sort_keys=True), binary=False)


def load_settings(run_dir: Path) -> TrainConfig:
    """Read the training config a run was started with."""
    path = Path(run_dir) / SETTINGS
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run directory (no {SETTINGS})")
    data = json.loads(path.read_text())
    # Runs from before the commit rule was a setting were trained under "enter".
    return TrainConfig.model_validate({"commit_on": "enter", **data["config"]})


def read_metrics(run_dir: Path) -> list[dict[str, Any]]:
    """Every record of a run's metrics.jsonl, in order (FileNotFoundError naming the run)."""
    path = Path(run_dir) / METRICS
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {METRICS} (not a run directory?)")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


class RunDir:
    """Owns the files of one run; metrics go to JSONL and TensorBoard at once."""

    def __init__(self, path: Path, config: TrainConfig, extra: dict[str, Any] | None = None):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        settings = {"config": config.model_dump(mode="json"), **(extra or {})}
        write_json_atomic(self.path / SETTINGS, settings)
        self._metrics = open(self.path / METRICS, "a", buffering=1)  # noqa: SIM115 (held open)
        self._tb: Any = None
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(self.path / "tb"))
        except ImportError:  # TensorBoard scalars are a convenience; JSONL is the record
            self._tb = None

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / CHECKPOINT

    def log(self, record: dict[str, Any], step: int) -> None:
        """Append one JSON line and the matching TensorBoard scalars."""
        self._metrics.write(json.dumps(record, sort_keys=True) + "\n")
        if self._tb is None:
            return
        # Zero-shot probe fields keep their own names (`zero_shot/x150/completion`).
        names = {**TB_NAMES, **{k: k for k in record if k.startswith("zero_shot/")}}
        for key, name in names.items():
            value = record.get(key)
            if isinstance(value, int | float) and math.isfinite(value):
                self._tb.add_scalar(name, value, step)

    def close(self) -> None:
        self._metrics.close()
        if self._tb is not None:
            self._tb.close()
