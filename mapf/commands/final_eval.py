"""End-of-training evaluation: held-out random patterns and `x` (learned vs random walk), and
`x` zero-shot at 150×150 with 550 agents (learned vs greedy)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mapf.commands.evaluation import PatternSpec, default_goals_range, evaluate, write_plot
from mapf.commands.zero_shot import ZeroShotProbe
from mapf.learn.evaluate import Network, policy_of
from mapf.learn.presets import TrainConfig
from mapf.learn.runner import net_spec
from mapf.learn.world_setup import view_fields
from mapf.world.baselines import GreedyPolicy, Policy, RandomPolicy


def final_evaluation(
    run_dir: Path, network: Network | list[Network], cfg: TrainConfig
) -> dict[str, Any]:
    """The learned network (θ̄, θ⁻ or the slots: `policy_of`) and random walk on the same
    held-out patterns; summary, plots and a GIF."""
    out = Path(run_dir) / "eval"
    out.mkdir(parents=True, exist_ok=True)
    spec = net_spec(cfg)
    size, steps = cfg.eval_size, cfg.max_steps
    goals = default_goals_range(cfg, size)
    summary: dict[str, Any] = {}
    for label, pattern, episodes in (
        ("random", PatternSpec(), cfg.eval_episodes),
        ("x", PatternSpec(shape="x"), 5),
    ):
        curves = {}
        policies = (("learned", policy_of(network, spec)), ("random_walk", RandomPolicy()))
        for name, policy in policies:
            gif = out / f"{label}.gif" if name == "learned" else None
            s, results = evaluate(policy, pattern, size=size, k=cfg.k, steps=steps,
                                  episodes=episodes, seed=0, goals_range=goals, gif=gif,
                                  commit_on=cfg.commit_on, view=view_fields(cfg),
                                  teams=cfg.teams)
            summary[f"{label}/{name}"] = s
            curves[name] = results
        write_plot(curves, steps, out / f"{label}_completion.png", f"{label} {size}x{size}")
    probe = ZeroShotProbe(episodes=3)
    curves = {}
    probed: tuple[tuple[str, Policy], ...] = (
        ("learned", policy_of(network, spec)), ("greedy", GreedyPolicy()))
    for name, probed_policy in probed:
        s, curves[name] = probe.run(probed_policy, cfg)
        summary[f"{probe.label}/{name}"] = s
    write_plot(curves, probe.steps, out / f"{probe.label}_completion.png",
               f"{probe.shape} {probe.size}x{probe.size}, {probe.agents} agents")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return {key: round(val["completion"], 4) for key, val in summary.items()}
