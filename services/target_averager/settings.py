"""MAPF_* settings of the target averager."""

from __future__ import annotations

from pydantic import Field

from services.settings import StateDir, TorchSettings


class AveragerSettings(TorchSettings):
    """MAPF_* settings of the target averager (see docs/services.md)."""

    # A round closes when every worker live at its first weights has sent, or this long after.
    round_deadline_s: float = Field(5.0, gt=0)
    weights_queue: int = Field(64, ge=1)
    # θ⁻ (version, weights), written at each broadcast: a restart serves it and goes on.
    state_dir: StateDir = None
