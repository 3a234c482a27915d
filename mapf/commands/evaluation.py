"""Evaluation set-up shared by `mapf eval` and the end of training: patterns, policies, outputs."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mapf.commands.targets import AVERAGE, TARGET
from mapf.learn.convnet import ConvSpec
from mapf.learn.ensemble import NetSpec, SlotEnsemble
from mapf.learn.evaluate import (
    EpisodeResult,
    LearnedPolicy,
    SlotsPolicy,
    TeamsPolicy,
    mean_curve,
    run_episode,
    summarize,
)
from mapf.learn.presets import TrainConfig
from mapf.world.baselines import Policy, make_baseline
from mapf.world.grid import CommitRule, GridWorld, WorldConfig
from mapf.world.pattern_files import load_pattern_file
from mapf.world.patterns import random_pattern
from mapf.world.render import plot_completion, render_frame, save_gif
from mapf.world.shapes import shape_mask, text_mask
from mapf.world.teams import split_among_teams, team_counts

HELD_OUT_SEED = 1_000_003  # evaluation patterns come from a stream training never draws from


@dataclass(frozen=True)
class PatternSpec:
    """Which goals to form: a named shape, a text, a file, or held-out random patterns."""

    shape: str | None = None
    text: str | None = None
    file: Path | None = None

    @property
    def label(self) -> str:
        if self.shape:
            return self.shape
        if self.text:
            return f"text:{self.text}"
        if self.file:
            return f"file:{Path(self.file).name}"
        return "random"

    def masks(
        self, size: int, episodes: int, seed: int, goals_range: tuple[int, int]
    ) -> Iterator[np.ndarray]:
        fixed: np.ndarray | None = None
        if self.shape:
            fixed = shape_mask(self.shape, size, size)
        elif self.text:
            fixed = text_mask(self.text, size, size)
        elif self.file:
            fixed = load_pattern_file(self.file, size, size)
        rng = np.random.default_rng(HELD_OUT_SEED + seed)
        for _ in range(episodes):
            yield fixed if fixed is not None else random_pattern(rng, size, size, goals_range[1],
                                                                   goals_range[0])


def default_network(run_dir: Path) -> Path:
    """RUN_DIR/average.pt when training wrote one, else RUN_DIR/target.pt."""
    average = run_dir / AVERAGE
    return average if average.is_file() else run_dir / TARGET


def load_target(
    run_dir: Path, target: Path | None = None
) -> tuple[torch.Tensor, NetSpec, dict[str, Any]]:
    """The learned network and its shape, as written by training: RUN_DIR/average.pt (θ̄, the
    tail average) when the run has one, else RUN_DIR/target.pt (θ⁻), or `target` (such as
    RUN_DIR/target.pt or a snapshot RUN_DIR/snapshots/target-015.1min.pt)."""
    path = Path(target) if target is not None else default_network(Path(run_dir))
    if not path.is_file():
        raise FileNotFoundError(f"no trained θ⁻ at {path}")
    data = torch.load(path, map_location="cpu")
    conv = data["spec"].get("conv")  # files from before the centralised baseline have none
    spec = NetSpec(int(data["spec"]["obs_dim"]), int(data["spec"]["n_actions"]),
                   tuple(int(h) for h in data["spec"]["hidden"]),
                   None if conv is None else ConvSpec(**conv))
    return data["flat"], spec, data


def load_slots(run_dir: Path, spec: NetSpec, n_slots: int, team: int = 0) -> SlotEnsemble:
    """A team's slot networks (MADDPG's actors) from the run's checkpoint."""
    path = Path(run_dir) / "checkpoint" / f"team{team or ''}.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no slot checkpoint in {run_dir} (missing {path})")
    ensemble = SlotEnsemble(spec, n_slots, seed=0)
    ensemble.load_state_dict(torch.load(path, map_location="cpu")["ensemble"])
    return ensemble


def make_policy(
    name: str, seed: int, run_dir: Path | None, cfg: TrainConfig | None,
    target: Path | None = None,
) -> Policy:
    """learned (θ̄ or θ⁻ as `default_network` picks, or the file `target`), slots (the team's
    own networks), or a baseline by name."""
    if name in ("learned", "slots"):
        if run_dir is None or cfg is None:
            raise ValueError(f"--policy {name} needs RUN_DIR (or --policy random|greedy|oracle)")
        path = Path(target) if target is not None else default_network(Path(run_dir))
        flat, spec, data = load_target(run_dir, path)
        if name == "slots" or cfg.evaluates_slots:  # independent targets, MADDPG: no θ⁻
            print(f"{name}: the slots of {run_dir}, round-robin", file=sys.stderr)
            slots = [SlotsPolicy(load_slots(run_dir, spec, cfg.slots, t)) for t in range(cfg.teams)]
            return slots[0] if cfg.teams == 1 else TeamsPolicy(slots)
        print(f"learned: {path}", file=sys.stderr)
        team_flats = data.get("team_flats")
        if cfg.teams > 1 and team_flats:  # each team's bodies by its own θ⁻
            return TeamsPolicy([LearnedPolicy(f, spec, seed=seed + t)
                                for t, f in enumerate(team_flats)])
        return LearnedPolicy(flat, spec, seed=seed)
    return make_baseline(name, seed=seed)


def evaluate(
    policy: Policy,
    pattern: PatternSpec,
    *,
    size: int,
    k: int,
    steps: int,
    episodes: int,
    seed: int,
    goals_range: tuple[int, int],
    commit_on: CommitRule = "stay",
    view: Mapping[str, Any] | None = None,
    agents: int | None = None,
    gif: Path | None = None,
    on_episode: Callable[[int, EpisodeResult], None] | None = None,
    teams: int = 1,
) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """Run the protocol; the first episode is recorded to a GIF when asked. `view`: the
    WorldConfig fields a learned policy's input needs (`world_setup.view_fields`). With
    `teams` > 1 each pattern is split among the teams (`split_among_teams`, one fixed
    direction) and the bodies with it (`team_counts`)."""
    config = WorldConfig(k=k, max_steps=steps, commit_on=commit_on, n_teams=teams,
                         **(view or {}))
    world = GridWorld(config, seed=seed)
    results: list[EpisodeResult] = []
    for i, goals in enumerate(pattern.masks(size, episodes, seed, goals_range)):
        if not goals.any():
            raise ValueError(f"pattern {pattern.label} has no goal cells at size {size}")
        record = _recorder(steps) if (gif is not None and i == 0) else None
        layout: np.ndarray = goals
        n_agents: int | tuple[int, ...] | None = agents
        if teams > 1:
            layout = split_among_teams(goals, teams, 0.0)
            n_agents = team_counts(layout, teams, agents)
        result = run_episode(world, layout, policy, steps, n_agents=n_agents, record=record)
        if record is not None and gif is not None:
            save_gif([f for f in result.frames if f is not None], gif)
            result.frames = []
        results.append(result)
        if on_episode:
            on_episode(i, result)
    summary = summarize(results)
    summary.update({"pattern": pattern.label, "size": size, "k": k, "steps": steps, "seed": seed,
                    "commit_on": commit_on, "teams": teams})
    return summary, results


def _recorder(steps: int) -> Callable[[GridWorld], Any]:
    """Keep at most ~120 frames so a 500-step GIF stays small."""
    every = max(1, steps // 120)

    def record(world: GridWorld) -> Any:
        if world.t % every and world.t != steps:
            return None
        return render_frame(world.goal_team, world.covered, world.positions, world.teams,
                            world.committed, world.obstacles)

    return record


def write_plot(curves: dict[str, list[EpisodeResult]], steps: int, path: Path, title: str) -> None:
    plot_completion({name: mean_curve(rs, steps) for name, rs in curves.items()}, path, title=title)


def default_goals_range(cfg: TrainConfig | None, size: int) -> tuple[int, int]:
    """Goal counts of held-out random patterns: the run's own densities at `size`, or (without
    a density range) its goal counts rescaled by area to `size`."""
    if cfg is None:
        hi = max(2, size * size // 24)
        return max(1, hi // 6), hi
    if cfg.density_max is not None:  # training drew densities: so do the held-out patterns
        area = size * size
        hi = max(1, min(round(cfg.density_max * area), area // 2))
        return min(max(cfg.goals_min, round(cfg.density_min * area)), hi), hi
    scale = (size / cfg.eval_size) ** 2
    return max(1, round(cfg.goals_min * scale)), max(1, round(cfg.goals_max * scale))
