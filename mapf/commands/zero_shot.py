"""The paper's headline probe: θ⁻ forming `x` zero-shot at 150×150 with 550 agents, 500 steps."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any

from mapf.commands.evaluation import PatternSpec, evaluate
from mapf.learn.evaluate import EpisodeResult, Network, policy_of
from mapf.learn.presets import TrainConfig
from mapf.learn.runner import net_spec
from mapf.learn.world_setup import view_fields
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
            commit_on=cfg.commit_on, view=view_fields(cfg), teams=cfg.teams,
        )

    def learned(self, network: Network | list[Network], cfg: TrainConfig) -> dict[str, Any]:
        """The network's summary on this probe (θ⁻, or the slots of independent learners)."""
        summary, _ = self.run(policy_of(network, net_spec(cfg)), cfg)
        return summary

    def record(
        self, network: Network | list[Network], cfg: TrainConfig, **context: Any
    ) -> dict[str, Any]:
        """One metrics.jsonl / TensorBoard record: `context` (episode, env_steps, wall_s, …)
        and `zero_shot/x150/completion` and `…/steps_to_85` of θ⁻ as it is now."""
        summary = self.learned(network, cfg)
        base = f"zero_shot/{self.label}"
        return {**context, f"{base}/completion": summary["completion"],
                f"{base}/steps_to_85": summary["steps_to_85"]}

    def describe(self, record: dict[str, Any]) -> str:
        """The progress line of a record."""
        return (f"zero-shot {self.shape} {self.size}x{self.size} ({self.agents} agents) at "
                f"{record['wall_s'] / 60:.1f} min, env step {record['env_steps']}: completion "
                f"{record[f'zero_shot/{self.label}/completion']:.3f}")


def _minutes(text: str) -> float:
    """argparse type of `--zero-shot-every`: a number of minutes, 0 or more."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of minutes: {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 minutes, got {text}")
    return value


def add_argument(parser: Any) -> None:
    """`--zero-shot-every MIN`, the same for `mapf train` and `mapf up`; a bad value stops the
    command while its arguments are parsed, before anything starts."""
    parser.add_argument("--zero-shot-every", type=_minutes, default=3.0, metavar="MIN",
                        help="evaluate θ⁻ on x at 150×150 (550 agents) every MIN minutes and "
                             "log it (zero_shot/x150/*); 0 = never")


class ProbeClock:
    """When the next probe is due: every `minutes` (never if 0), from `start` on."""

    def __init__(self, minutes: float, start: float) -> None:
        if minutes < 0:
            raise ValueError(f"--zero-shot-every must be >= 0 minutes, got {minutes}")
        self.every_s = minutes * 60
        self.next = start + self.every_s if minutes > 0 else None

    def due(self, now: float) -> bool:
        if self.next is None or now < self.next:
            return False
        self.next = now + self.every_s
        return True
