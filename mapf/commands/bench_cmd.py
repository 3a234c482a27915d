"""`mapf bench …`: benchmarks whose last line is one JSON object (`ratio` vs a baseline)."""

from __future__ import annotations

import argparse
import json
from typing import Any


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bench", help="benchmarks (last line: one JSON object)")
    which = p.add_subparsers(dest="bench", required=True)
    w = which.add_parser("world", help="agent-steps/s of step + observe")
    w.add_argument("--size", type=int, default=150)
    w.add_argument("--agents", type=int, default=550)
    w.add_argument("--k", type=int, default=6)
    w.add_argument("--steps", type=int, default=200)
    w.add_argument("--seed", type=int, default=0)
    w.set_defaults(func=run_world)


def run_world(args: argparse.Namespace) -> int:
    from bench.world import run

    result = run(size=args.size, agents=args.agents, k=args.k, steps=args.steps, seed=args.seed)
    print(json.dumps(result))
    return 0
