"""Settings the services share beyond ServiceSettings: the training preset with overrides, torch."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, Field, ValidationError, ValidationInfo, field_validator

from mapf.learn.presets import TrainConfig, get_preset
from mapf.wire.settings import ServiceSettings
from mapf.world.grid import CommitRule


def _brief(e: ValidationError) -> str:
    errs = e.errors(include_url=False)
    return "; ".join(
        f"{'.'.join(map(str, x['loc'])) or 'preset'}: {str(x['msg']).removeprefix('Value error, ')}"
        for x in errs[:3]
    )


def parse_cpus(text: str) -> set[int]:
    """The CPU ids of a list like "0,2-3" that this machine has; ValueError otherwise."""
    cpus: set[int] = set()
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            cpus.update(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise ValueError(f"not a CPU list like 0,2-3: {text!r}") from None
    have = os.sched_getaffinity(0)
    if not cpus or not cpus <= have:
        missing = sorted(cpus - have) or text
        raise ValueError(f"CPUs {missing} not available here (have {sorted(have)})")
    return cpus


def _state_dir(v: Path | None) -> Path | None:
    if v is not None and v.exists() and not v.is_dir():
        raise ValueError(f"{v} exists and is not a directory")
    return v


# MAPF_STATE_DIR of the env worker, agent worker and averager: where each keeps the state a
# restart continues from (mapf/service_state.py names the files). None: nothing kept.
StateDir = Annotated[Path | None, AfterValidator(_state_dir)]


class PresetSettings(ServiceSettings):
    """A service that needs the team's TrainConfig: MAPF_PRESET plus MAPF_PRESET_OVERRIDES.

    MAPF_PRESET_OVERRIDES is a JSON object of TrainConfig fields, e.g. '{"lr": 1e-3,
    "target_every": 100}'. Every service of a run must get the same preset and overrides:
    the averager's θ⁻ version 0 and the workers' initial weights come from them.
    """

    preset_overrides: dict[str, Any] = Field(default_factory=dict)
    # The commit rule (DESIGN §3), on top of the preset and its overrides; None: theirs.
    commit_on: CommitRule | None = None

    @field_validator("preset_overrides")
    @classmethod
    def _valid_overrides(cls, v: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        preset = info.data.get("preset")
        if preset is None:  # the preset itself is invalid and reported on its own
            return v
        unknown = sorted(set(v) - set(TrainConfig.model_fields))
        if unknown:
            raise ValueError(f"unknown preset field(s) {', '.join(unknown)}")
        try:
            TrainConfig.model_validate({**get_preset(preset).model_dump(), **v})
        except ValidationError as e:
            raise ValueError(_brief(e)) from None
        return v

    def train_config(self) -> TrainConfig:
        """The preset with the overrides applied (validated at load time)."""
        base = get_preset(self.preset).model_dump()
        rule = {} if self.commit_on is None else {"commit_on": self.commit_on}
        return TrainConfig.model_validate({**base, **self.preset_overrides, **rule})


class TorchSettings(PresetSettings):
    """A service that runs torch: how many threads it may use.

    One thread by default: two torch threads per process collapse when several processes
    share two cores (measured, NOTES).
    """

    torch_threads: int = Field(1, ge=1, le=1024)
    # CPUs the working thread stays on, e.g. "1" or "0,2-3" (None: wherever the OS puts it).
    # `mapf up` gives each agent worker its own core when there are enough: a training loop
    # that keeps its core keeps its caches (README "Assumptions").
    cpus: str | None = None

    @field_validator("cpus")
    @classmethod
    def _cpu_list(cls, v: str | None) -> str | None:
        if v is not None:
            parse_cpus(v)
        return v

    def apply_torch(self) -> None:
        """Threads, CPUs and float modes for this process (call once, before any work).

        Called from the loop's thread after the session is open: the affinity then holds
        the working thread (and threads it starts), not zenoh's network threads.
        """
        import torch

        if self.cpus is not None:
            os.sched_setaffinity(0, parse_cpus(self.cpus))
        torch.set_num_threads(self.torch_threads)
        # Denormal Adam moments cost ~8x per step on CPU (mapf/commands/train_cmd.py).
        torch.set_flush_denormal(True)
