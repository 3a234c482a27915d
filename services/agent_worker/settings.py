"""MAPF_* settings of an agent worker."""

from __future__ import annotations

from pydantic import Field, field_validator

from services.settings import StateDir, TorchSettings


class AgentSettings(TorchSettings):
    """MAPF_* settings of an agent worker (see docs/services.md)."""

    slots: int | None = Field(None, ge=1)  # default: the preset's slots
    device: str = "cpu"
    seed: int | None = None  # acting rng; default: preset seed + crc32(service id)
    target_wait_s: float = Field(5.0, ge=0)  # at start: how long to try fetching θ⁻
    sample_timeout_s: float = Field(2.0, gt=0)
    # Updates' worth of transitions one sample query fetches: every query costs a get, a
    # reply and their wake-ups in two processes, more than the bytes (README "Assumptions").
    batches_per_query: int = Field(8, ge=1, le=64)
    # Env steps of finished transitions per TransitionsMsg (and at every episode end): each
    # message costs a put, a wake-up and a decode in the replay, more than its bytes.
    push_every: int = Field(4, ge=1, le=1000)
    not_yet_backoff_s: float = Field(0.2, ge=0)
    obs_queue: int = Field(256, ge=1)
    # Slots, optimizer, θ⁻ and acting rng, written at a clean stop and every state_every_s
    # (what a SIGKILL can lose): a restart with the same service id continues them.
    state_dir: StateDir = None
    state_every_s: float = Field(60.0, gt=0)

    @field_validator("device")
    @classmethod
    def _device(cls, v: str) -> str:
        if v != "cpu" and v != "cuda" and not v.startswith("cuda:"):
            raise ValueError(f"choose cpu, cuda or cuda:N (got {v!r})")
        if v.startswith("cuda"):
            import torch  # only here: a bad setting should fail before torch loads

            if not torch.cuda.is_available():
                raise ValueError(f"{v}: CUDA is not available on this machine")
        return v
