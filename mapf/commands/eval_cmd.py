"""`mapf eval`: drive any number of bodies zero-shot on any pattern; report completion."""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

from mapf.commands.argtypes import non_negative_int, positive_int
from mapf.commands.evaluation import (
    PatternSpec,
    default_goals_range,
    evaluate,
    make_policy,
    write_plot,
)
from mapf.learn.evaluate import EpisodeResult, mean_curve
from mapf.learn.presets import TrainConfig
from mapf.learn.world_setup import view_fields
from mapf.rundir import load_settings
from mapf.world.grid import COMMIT_RULES, CommitRule, WorldConfig

POLICIES = ("learned", "slots", "random", "greedy", "route", "oracle")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("eval", help="evaluate a trained team (or a baseline policy)")
    p.add_argument("run_dir", nargs="?", type=Path, default=None, help="a training run directory")
    p.add_argument("--policy", choices=POLICIES, default="learned")
    pat = p.add_mutually_exclusive_group()
    pat.add_argument("--shape", default=None, help="x | o | house | dolphin | mandala")
    pat.add_argument("--text", default=None, help="a text string to spell")
    pat.add_argument("--pattern-file", type=Path, default=None, help=".npy mask or image")
    p.add_argument("--size", type=positive_int, default=None,
                   help="grid side (default: training size)")
    p.add_argument("--agents", type=positive_int, default=None,
                   help="bodies (default: one per goal)")
    p.add_argument("--steps", type=positive_int, default=None,
                   help="episode length (default: training's)")
    p.add_argument("--episodes", type=positive_int, default=None)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--k", type=positive_int, default=None,
                   help="view radius (baselines without RUN_DIR)")
    p.add_argument("--commit-on", choices=COMMIT_RULES, default=None,
                   help="commit rule (default: the run's own; stay without RUN_DIR)")
    p.add_argument("--teams", type=positive_int, default=None,
                   help="split the pattern among this many teams (default: the run's teams, "
                        "1 without RUN_DIR); a learned team runs only with its own count")
    p.add_argument("--json", type=Path, default=None, help="write the summary here")
    p.add_argument("--target", type=Path, default=None,
                   help="network file for the learned policy (default RUN_DIR/average.pt, "
                        "the tail average θ̄, when the run has one, else RUN_DIR/target.pt), "
                        "e.g. RUN_DIR/target.pt (the last θ⁻) or a snapshot "
                        "RUN_DIR/snapshots/target-015.1min.pt")
    p.add_argument("--gif", type=Path, default=None, help="write the first episode as a GIF")
    p.add_argument("--plot", type=Path, default=None, help="completion-over-time PNG")
    p.set_defaults(func=run)


def _resolve(args: argparse.Namespace) -> tuple[TrainConfig | None, int, int, int, int]:
    """Run config and the size / k / steps / teams the protocol uses."""
    cfg = load_settings(args.run_dir) if args.run_dir else None
    if cfg is None and args.policy in ("learned", "slots"):
        raise ValueError(f"--policy {args.policy} needs RUN_DIR (or --policy random|greedy|oracle)")
    missing = [flag for flag, v in (("--size", args.size), ("--k", args.k)) if v is None]
    if cfg is None and missing:
        raise ValueError(f"--policy {args.policy} without RUN_DIR needs {' and '.join(missing)} "
                         "(grid side, view radius)")
    own_nets = args.policy in ("learned", "slots")
    if cfg is not None and args.k is not None and args.k != cfg.k and own_nets:
        raise ValueError(f"--k {args.k}: the learned team sees k={cfg.k}")
    size = args.size or (cfg.eval_size if cfg else 0)
    k = args.k or (cfg.k if cfg else 0)
    steps = args.steps or (cfg.max_steps if cfg else 4 * size)
    for name, value in (("--size", size), ("--k", k), ("--steps", steps)):
        if value <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    if args.agents is not None and args.agents <= 0:
        raise ValueError(f"--agents must be positive, got {args.agents}")
    teams = eval_teams(args.teams, cfg, own_nets)
    if args.agents is not None and args.agents < teams:
        raise ValueError(f"--agents {args.agents}: fewer bodies than --teams {teams}")
    return cfg, size, k, steps, teams


def eval_teams(asked: int | None, cfg: TrainConfig | None, own_nets: bool) -> int:
    """The team count to evaluate with: the one asked for, else the run's; a learned network
    sees one channel per other team, so it runs only with the count it was trained with."""
    teams = asked or (cfg.teams if cfg is not None else 1)
    if own_nets and cfg is not None and teams != cfg.teams:
        raise ValueError(f"--teams {teams}: this run's networks were trained with {cfg.teams} "
                         f"team(s) and see that many teams' channels")
    if not 1 <= teams <= 5:
        raise ValueError(f"--teams must lie in 1..5, got {teams}")
    return teams


def commit_rule(asked: CommitRule | None, cfg: TrainConfig | None) -> CommitRule:
    """The rule to evaluate under: the one asked for, else the run's own, else the world's
    default."""
    if asked is not None:
        return asked
    return cfg.commit_on if cfg is not None else WorldConfig().commit_on


def _default_plot(run_dir: Path | None, stem: str) -> Path:
    """RUN_DIR/eval/<stem>.png, or ./<stem>.png for baselines without a run."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem)
    return (run_dir / "eval" if run_dir else Path(".")) / f"eval-{safe}.png"


def run(args: argparse.Namespace) -> int:
    cfg, size, k, steps, teams = _resolve(args)
    pattern = PatternSpec(shape=args.shape, text=args.text, file=args.pattern_file)
    fixed = pattern.label != "random"
    episodes = args.episodes or (3 if fixed else (cfg.eval_episodes if cfg else 100))
    policy = make_policy(args.policy, args.seed, args.run_dir, cfg, args.target)

    def on_episode(i: int, r: EpisodeResult) -> None:
        print(f"episode {i + 1}/{episodes}: completion {r.completion:.3f} "
              f"({r.n_agents} agents, {r.n_goals} goals)", file=sys.stderr, flush=True)

    summary, results = evaluate(
        policy, pattern, size=size, k=k, steps=steps, episodes=episodes, seed=args.seed,
        goals_range=default_goals_range(cfg, size), agents=args.agents, gif=args.gif,
        on_episode=on_episode, commit_on=commit_rule(args.commit_on, cfg),
        view=view_fields(cfg) if cfg is not None else None,
        teams=teams,
    )
    summary["policy"] = args.policy
    plot = args.plot or (args.json.with_suffix(".png") if args.json else _default_plot(
        args.run_dir, f"{pattern.label}-{args.policy}-{size}"))
    plot.parent.mkdir(parents=True, exist_ok=True)
    write_plot({args.policy: results}, steps, plot, f"{pattern.label} {size}x{size}")
    print(f"completion-over-time plot: {plot}", file=sys.stderr)
    print(f"{args.policy} on {pattern.label} {size}x{size} (commit on {summary['commit_on']}): "
          f"completion {summary['completion']:.3f}, "
          f"success {summary['success']:.2f}, steps to 85% {summary['steps_to_85']}, "
          f"steps to 100% {summary['steps_to_100']}")
    if args.json:  # the file also keeps each episode and the curve (`mapf reproduce` reads them)
        detail = {"episode_completions": [r.completion for r in results],
                  "episode_rewards": [r.reward_per_agent for r in results],
                  "curve": mean_curve(results, steps)}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({**summary, **detail}, indent=2))
    print(json.dumps(summary))
    return 0
