"""MAPF_* settings of the replay service: table size, min size, rate limiter, checkpoints."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, ValidationInfo, field_validator

from mapf.learn.rate_limit import SampleToInsertRatio
from mapf.wire.messages import SAMPLE_MAX_N
from services.settings import PresetSettings


class ReplaySettings(PresetSettings):
    """MAPF_* settings of the replay service (see docs/services.md)."""

    capacity: int | None = Field(None, ge=1)  # default: the preset's replay_capacity
    min_size: int | None = Field(None, ge=1)  # default: the preset's min_replay
    samples_per_insert: float | None = Field(None, gt=0)  # None: no rate limiter
    error_buffer: float | None = Field(None, gt=0)  # default: 4096 × max(1, SPI)
    max_sample: int = Field(SAMPLE_MAX_N, ge=1)  # largest n a sample query may ask for
    insert_queue: int = Field(4096, ge=1)
    checkpoint_dir: Path | None = None  # None: no checkpoints, nothing restored
    checkpoint_every_s: float = Field(60.0, gt=0)

    @field_validator("error_buffer")
    @classmethod
    def _wide_enough(cls, v: float | None, info: ValidationInfo) -> float | None:
        spi = info.data.get("samples_per_insert")
        if v is not None and spi is not None and v < max(1.0, spi):
            raise ValueError(f"must be >= max(1, MAPF_SAMPLES_PER_INSERT = {spi}) (got {v})")
        return v

    def limiter(self) -> SampleToInsertRatio | None:
        if self.samples_per_insert is None:
            return None
        spi = self.samples_per_insert
        buf = self.error_buffer if self.error_buffer is not None else 4096 * max(1.0, spi)
        return SampleToInsertRatio(spi, self.min_size or self.train_config().min_replay, buf)
