"""`mapf suite`: every named shape × every policy on one protocol, as a table and one JSON line."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from mapf.commands.argtypes import non_negative_int, positive_int
from mapf.commands.eval_cmd import commit_rule
from mapf.commands.evaluation import PatternSpec, default_goals_range, evaluate, make_policy
from mapf.learn.world_setup import view_fields
from mapf.rundir import load_settings
from mapf.world.grid import COMMIT_RULES
from mapf.world.shapes import SHAPES

SUITE_POLICIES = ("learned", "random", "greedy", "oracle")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("suite", help="zero-shot table: shapes × policies (learned vs baselines)")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--shapes", default=",".join(SHAPES), help="comma-separated shape names")
    p.add_argument("--policies", default=",".join(SUITE_POLICIES))
    p.add_argument("--size", type=positive_int, default=150)
    p.add_argument("--steps", type=positive_int, default=500)
    p.add_argument("--agents", default="x=550", help="NAME=N pairs; other shapes get |P| agents")
    p.add_argument("--episodes", type=positive_int, default=3,
                   help="seeded episodes per cell (mean)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--commit-on", choices=COMMIT_RULES, default=None,
                   help="commit rule (default: the run's own)")
    p.add_argument("--out", type=Path, default=None, help="directory for JSON and GIFs")
    p.add_argument("--target", type=Path, default=None,
                   help="network file for the learned policy (default RUN_DIR/average.pt, "
                        "the tail average θ̄, when the run has one, else RUN_DIR/target.pt), "
                        "e.g. RUN_DIR/target.pt (the last θ⁻) or a snapshot "
                        "RUN_DIR/snapshots/target-015.1min.pt")
    p.set_defaults(func=run)


def _agents(spec: str) -> dict[str, int]:
    pairs: dict[str, int] = {}
    for item in filter(None, spec.split(",")):
        name, sep, count = item.partition("=")
        if not sep or not count.isdigit() or int(count) < 1:
            raise ValueError(f"--agents {item!r}: expected NAME=N with N ≥ 1")
        pairs[name] = int(count)
    return pairs


def run(args: argparse.Namespace) -> int:
    cfg = load_settings(args.run_dir)
    shapes = [s for s in args.shapes.split(",") if s]
    policies = [p for p in args.policies.split(",") if p]
    agents = _agents(args.agents)
    rule = commit_rule(args.commit_on, cfg)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for shape in shapes:
        for name in policies:
            started = time.monotonic()
            policy = make_policy(name, args.seed, args.run_dir, cfg, args.target)
            gif = args.out / f"{shape}_{name}.gif" if args.out and name == "learned" else None
            summary, _ = evaluate(
                policy, PatternSpec(shape=shape), size=args.size, k=cfg.k, steps=args.steps,
                episodes=args.episodes, seed=args.seed,
                goals_range=default_goals_range(cfg, args.size), agents=agents.get(shape),
                gif=gif, commit_on=rule, view=view_fields(cfg), teams=cfg.teams,
            )
            table.setdefault(shape, {})[name] = summary
            print(f"{shape:8s} {name:8s} completion {summary['completion']:.3f} "
                  f"({summary['agents']:.0f} agents, {summary['goals']:.0f} goals, "
                  f"{time.monotonic() - started:.0f} s)", file=sys.stderr, flush=True)
            if args.out:
                (args.out / f"{shape}_{name}.json").write_text(json.dumps(summary, indent=2))
    print_table(table, policies)
    completion = {shape: {name: round(row[name]["completion"], 4) for name in row}
                  for shape, row in table.items()}
    steps = {shape: {f"{name}_steps_to_{level}": row[name][f"steps_to_{level}"]
                     for name in row for level in (85, 100)} for shape, row in table.items()}
    print(json.dumps({"size": args.size, "steps": args.steps, "episodes": args.episodes,
                      "commit_on": rule, "completion": completion, "steps_to": steps}))
    return 0


def _steps(value: float | None) -> str:
    return "—" if value is None else f"{value:.0f}"


def print_table(table: dict[str, dict[str, dict[str, Any]]], policies: list[str]) -> None:
    """Completion per shape and policy, learned ÷ oracle, and steps to 85 % / 100 %."""
    ratio = "learned" in policies and "oracle" in policies
    header = "shape     " + "".join(f"{p:>9s}" for p in policies)
    header += "  ÷oracle" if ratio else ""
    header += "".join(f"  {p} s85/s100" for p in ("learned", "oracle") if p in policies)
    print(header)
    for shape, row in table.items():
        line = f"{shape:10s}" + "".join(f"{row[p]['completion']:9.3f}" for p in policies)
        if ratio:
            oracle = row["oracle"]["completion"]
            line += f"{row['learned']['completion'] / oracle if oracle else float('nan'):9.3f}"
        for p in ("learned", "oracle"):
            if p in policies:
                cell = f"{_steps(row[p]['steps_to_85'])}/{_steps(row[p]['steps_to_100'])}"
                line += f"  {cell:>{len(p) + 10}s}"
        print(line)
