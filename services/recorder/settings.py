"""MAPF_* settings of the recorder (the run directory of a compose or multi-host run)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from services.settings import PresetSettings


class RecorderSettings(PresetSettings):
    """MAPF_* settings of the recorder (see docs/services.md)."""

    run_dir: Path = Path("runs/recorded")  # metrics.jsonl, tb/, target.pt, average.pt
    target_every_s: float = Field(30.0, gt=0)  # also ask the averager for θ⁻ this often
