"""A run's network files: θ⁻ (target.pt, snapshots) and θ̄ (average.pt, the tail average)."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import torch

from mapf.learn.averaging import TailAverage
from mapf.learn.ensemble import NetSpec
from mapf.learn.presets import TrainConfig

TARGET = "target.pt"
AVERAGE = "average.pt"

log = logging.getLogger("mapf.targets")


def write_network(path: Path, flat: torch.Tensor, spec: NetSpec, **meta: Any) -> None:
    """One network with its shape, what `mapf eval` loads, written atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    spec_d = {"obs_dim": spec.obs_dim, "n_actions": spec.n_actions, "hidden": list(spec.hidden),
              "conv": None if spec.conv is None else dataclasses.asdict(spec.conv)}
    torch.save({"flat": flat.detach().cpu(), "spec": spec_d, **meta}, tmp)
    tmp.replace(path)


def run_fraction(elapsed_s: float, minutes: float | None, episode: int, episodes: int) -> float:
    """How far the run is: the larger of its share of the episodes and of the time budget."""
    fraction = episode / max(episodes, 1)
    if minutes:
        fraction = max(fraction, elapsed_s / (minutes * 60.0))
    return fraction


class RunAverage:
    """θ̄ of one run: every θ⁻ round from `cfg.target_average_from` of the run on, averaged;
    kept in RUN/average.pt, which a resumed run (`resume`) continues and a new one replaces."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, spec: NetSpec, resume: bool) -> None:
        # Independent targets and MADDPG have no θ⁻ to average (their slots are evaluated
        # instead); with several teams each team's own θ⁻ is evaluated.
        self.start = None if cfg.evaluates_slots or cfg.teams > 1 else cfg.target_average_from
        self.path = Path(run_dir) / AVERAGE
        self.spec, self.k = spec, cfg.k
        self.average = TailAverage()
        if resume and self.start is not None and self.path.is_file():
            data = torch.load(self.path, map_location="cpu")
            self.average.restore(data["flat"], int(data["rounds"]), int(data["version"]))
        elif not resume:  # an earlier run's θ̄ in this directory is not this run's
            self.path.unlink(missing_ok=True)

    @property
    def rounds(self) -> int:
        return self.average.count

    def offer(self, flat: torch.Tensor | None, version: int, fraction: float) -> bool:
        """Take θ⁻ of `version` into θ̄ once the run is far enough (each version once);
        whether it was taken."""
        if flat is None or self.start is None or fraction < self.start:
            return False
        if version < self.average.last_version:  # θ⁻ numbering restarted: another team
            log.warning("θ⁻ version %d after %d: θ̄ starts over", version,
                        self.average.last_version)
            self.average = TailAverage()
        if not self.average.add(flat, version):
            return False
        if self.average.count == 1:
            log.info("θ̄: averaging θ⁻ from version %d (%.0f %% of the run)", version,
                     100 * fraction)
        return True

    def save(self, env_steps: int) -> None:
        if self.average.count == 0:
            return
        write_network(self.path, self.average.mean(), self.spec, rounds=self.average.count,
                      version=self.average.last_version, k=self.k, env_steps=env_steps,
                      averaged_from=self.start)

    def network(self, last_target: torch.Tensor) -> torch.Tensor:
        """What evaluation should drive bodies with: θ̄ once it holds a round, else θ⁻."""
        return self.average.mean() if self.average.count else last_target

    def describe(self) -> str:
        if self.average.count == 0:
            return "θ⁻ (no tail average)"
        return (f"θ̄ = mean of {self.average.count} θ⁻ rounds from {100 * (self.start or 0):.0f} % "
                f"of the run ({AVERAGE})")
