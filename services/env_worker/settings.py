"""MAPF_* settings of the env worker."""

from __future__ import annotations

from pydantic import Field

from mapf.wire.settings import Id
from services.settings import PresetSettings, StateDir


class EnvSettings(PresetSettings):
    """MAPF_* settings of the env worker (see docs/services.md)."""

    env_id: Id | None = None  # default: the service id (hostname-pid)
    action_deadline_s: float = Field(1.0, gt=0)  # missing actions after this count as STAY
    resend_after_s: float = Field(0.2, gt=0)  # first resend of a late worker's obs (at least)
    max_episodes: int = Field(0, ge=0)  # 0: until stopped
    minutes: float = Field(0.0, ge=0)  # 0: until stopped
    seed: int | None = None  # default: preset seed + crc32(env id)
    worker_query_timeout_s: float = Field(1.0, gt=0)
    act_queue: int = Field(1024, ge=1)
    # Live-view frames per second, sent only while a viewer subscribes; 0: never.
    frame_hz: float = Field(4.0, ge=0, le=60)
    # Episode, global step and rngs, written at each episode end: a restart continues them.
    state_dir: StateDir = None
