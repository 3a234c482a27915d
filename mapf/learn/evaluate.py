"""One evaluation protocol for every policy: completion over time, success, steps to 85/100 %."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from mapf.learn.acting import round_robin_slots
from mapf.learn.ensemble import NetSpec, SlotEnsemble, q_forward
from mapf.learn.inputs import input_tensor
from mapf.world.baselines import Policy
from mapf.world.grid import GridWorld, Observation

SUCCESS_THRESHOLD = 0.85


class LearnedPolicy:
    """θ⁻ drives every body greedily (ε = 0): one network, one batched forward per step."""

    def __init__(self, target_flat: torch.Tensor, spec: NetSpec, eps: float = 0.0, seed: int = 0):
        self.flat = target_flat
        self.spec = spec
        self.eps = eps
        self.rng = np.random.default_rng(seed)

    def reset(self, world: GridWorld) -> None:
        pass

    @torch.no_grad()
    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        x = input_tensor(obs.spatial, obs.features).to(self.flat.device)
        greedy = q_forward(self.flat, self.spec, x).argmax(dim=1).cpu().numpy()
        if self.eps > 0:
            explore = self.rng.random(greedy.shape[0]) < self.eps
            greedy = np.where(explore, self.rng.integers(0, 5, greedy.shape[0]), greedy)
        return greedy.astype(np.int64)


# What evaluation drives bodies with: one network's flat parameters (θ⁻, θ̄, the lead net),
# or a team's slots round-robin (independent learners have no one network).
Network = torch.Tensor | SlotEnsemble


def policy_of(network: Network | Sequence[Network], spec: NetSpec) -> Policy:
    """The greedy policy of `network`; given one network per team, each team's bodies are
    driven by their own team's."""
    if isinstance(network, SlotEnsemble):
        return SlotsPolicy(network)
    if isinstance(network, torch.Tensor):
        return LearnedPolicy(network, spec)
    if len(network) == 1:
        return policy_of(network[0], spec)
    return TeamsPolicy([policy_of(n, spec) for n in network])


class TeamsPolicy:
    """Team t's bodies act by `policies[t]` on their own observations (multi-team runs)."""

    def __init__(self, policies: Sequence[Policy]) -> None:
        self.policies = list(policies)

    def reset(self, world: GridWorld) -> None:
        if world.config.n_teams != len(self.policies):
            raise ValueError(f"{len(self.policies)} teams' networks for a world of "
                             f"{world.config.n_teams} teams")
        for policy in self.policies:
            policy.reset(world)

    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        actions = np.zeros(world.n_agents, dtype=np.int64)
        for team, policy in enumerate(self.policies):  # a loop over teams
            mine = np.flatnonzero(world.teams == team)
            if mine.size:
                part = Observation(spatial=obs.spatial[mine], features=obs.features[mine])
                actions[mine] = policy.act(world, part)
        return actions


class SlotsPolicy:
    """The team's own slot networks drive the bodies round-robin (body i → slot i mod S), greedy."""

    def __init__(self, ensemble: SlotEnsemble) -> None:
        self.ensemble = ensemble

    def reset(self, world: GridWorld) -> None:
        pass

    @torch.no_grad()
    def act(self, world: GridWorld, obs: Observation) -> np.ndarray:
        x = input_tensor(obs.spatial, obs.features).to(self.ensemble.device)
        slots = round_robin_slots(x.shape[0], self.ensemble.n_slots)
        q = self.ensemble.act_values(slots, x)
        return q.argmax(dim=1).cpu().numpy().astype(np.int64)


@dataclass
class EpisodeResult:
    """What one evaluation episode measured."""

    completion: float
    curve: list[float]
    steps_to_85: int | None
    steps_to_100: int | None
    collisions: int
    reward_per_agent: float
    n_agents: int
    n_goals: int
    frames: list[Any] = field(default_factory=list)
    team_completion: list[float] = field(default_factory=list)  # per team, at the end

    @property
    def success(self) -> bool:
        return self.completion >= SUCCESS_THRESHOLD


def _first_reach(curve: Sequence[float], level: float) -> int | None:
    hits = [i + 1 for i, c in enumerate(curve) if c >= level - 1e-9]
    return hits[0] if hits else None


def run_episode(
    world: GridWorld,
    goals: np.ndarray,
    policy: Policy,
    steps: int,
    n_agents: int | Sequence[int] | None = None,
    record: Callable[[GridWorld], Any] | None = None,
) -> EpisodeResult:
    """Run one episode of at most `steps` steps (overrides the world's max_steps only downwards)."""
    obs = world.reset(goals, n_agents=n_agents)
    policy.reset(world)
    curve: list[float] = []
    frames = [record(world)] if record else []
    total_reward = 0.0
    collisions = 0
    for _ in range(steps):
        result = world.step(policy.act(world, obs))
        obs = result.obs
        total_reward += float(result.rewards.sum())
        collisions += result.collisions
        curve.append(world.completion())
        if record:
            frames.append(record(world))
        if result.done:
            break
    return EpisodeResult(
        completion=curve[-1] if curve else world.completion(),
        curve=curve,
        steps_to_85=_first_reach(curve, SUCCESS_THRESHOLD),
        steps_to_100=_first_reach(curve, 1.0),
        collisions=collisions,
        reward_per_agent=total_reward / max(world.n_agents, 1),
        n_agents=world.n_agents,
        n_goals=int((world.goal_team >= 0).sum()),
        frames=frames,
        team_completion=[float(c) for c in world.team_completion()],
    )


def _mean_reached(values: list[int | None]) -> float | None:
    reached = [v for v in values if v is not None]
    return float(np.mean(reached)) if reached else None


def summarize(results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """Means over episodes; steps_to_* average the episodes that reached it (null if none)."""
    if not results:
        raise ValueError("no episodes to summarise")
    return {
        "episodes": len(results),
        "completion": float(np.mean([r.completion for r in results])),
        "completion_median": float(np.median([r.completion for r in results])),
        "success": float(np.mean([r.success for r in results])),
        "steps_to_85": _mean_reached([r.steps_to_85 for r in results]),
        "steps_to_100": _mean_reached([r.steps_to_100 for r in results]),
        "reached_85": float(np.mean([r.steps_to_85 is not None for r in results])),
        "reached_100": float(np.mean([r.steps_to_100 is not None for r in results])),
        "collisions_per_step": float(
            np.mean([r.collisions / max(len(r.curve), 1) for r in results])
        ),
        "reward_per_agent": float(np.mean([r.reward_per_agent for r in results])),
        "agents": float(np.mean([r.n_agents for r in results])),
        "goals": float(np.mean([r.n_goals for r in results])),
        "team_completion": [float(c) for c in np.mean([r.team_completion for r in results], 0)],
    }


def mean_curve(results: Sequence[EpisodeResult], steps: int) -> list[float]:
    """Completion over time averaged over episodes (an ended episode holds its final value)."""
    padded = [r.curve + [r.completion] * (steps - len(r.curve)) for r in results]
    return [float(v) for v in np.mean(np.array(padded), axis=0)] if padded else []
