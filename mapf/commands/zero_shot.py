"""The paper's headline probe: θ⁻ forming `x` zero-shot at 150×150 with 550 agents, 500 steps."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from mapf.commands.evaluation import PatternSpec, evaluate
from mapf.learn.evaluate import EpisodeResult, LearnedPolicy
from mapf.learn.presets import TrainConfig
from mapf.learn.runner import net_spec
from mapf.world.baselines import Policy


@dataclass(frozen=True)
class ZeroShotProbe:
    """One fixed protocol (Fig. 9 of the paper); `episodes` seeded episodes, seeds 0, 1, …."""

    shape: str = "x"
    size: int = 150
    agents: int | None = 550
    steps: int = 500
    episodes: int = 1

    @property
    def label(self) -> str:
        return f"{self.shape}{self.size}"

    def run(
        self, policy: Policy, cfg: TrainConfig
    ) -> tuple[dict[str, Any], list[EpisodeResult]]:
        """Summary (completion, steps to 85 %, …) and the episodes, under the run's rule."""
        return evaluate(
            policy, PatternSpec(shape=self.shape), size=self.size, k=cfg.k, steps=self.steps,
            episodes=self.episodes, seed=0, goals_range=(1, 1), agents=self.agents,
            commit_on=cfg.commit_on,
        )

    def learned(self, target_flat: torch.Tensor, cfg: TrainConfig) -> dict[str, Any]:
        """θ⁻'s summary on this probe."""
        summary, _ = self.run(LearnedPolicy(target_flat, net_spec(cfg)), cfg)
        return summary


def probe_metrics(probe: ZeroShotProbe, summary: dict[str, Any]) -> dict[str, Any]:
    """The metrics.jsonl / TensorBoard fields of one probe: `zero_shot/x150/completion`, …."""
    base = f"zero_shot/{probe.label}"
    return {
        f"{base}/completion": summary["completion"],
        f"{base}/steps_to_85": summary["steps_to_85"],
    }
