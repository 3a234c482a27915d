"""`mapf bench …`: benchmarks whose last line is one JSON object (`ratio` vs a baseline)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mapf.commands.argtypes import (
    non_negative_int,
    positive_float,
    positive_int,
    positive_int_list,
)
from mapf.world.grid import COMMIT_RULES


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bench", help="benchmarks (last line: one JSON object)")
    which = p.add_subparsers(dest="bench", required=True)
    w = which.add_parser("world", help="agent-steps/s of step + observe vs a naive loop or "
                                       "MAgent2 (--against magent2)")
    w.add_argument("--size", type=positive_int, default=150)
    w.add_argument("--agents", type=positive_int, default=550)
    w.add_argument("--k", type=positive_int, default=6)
    w.add_argument("--steps", type=positive_int, default=200)
    w.add_argument("--seed", type=non_negative_int, default=0)
    w.add_argument("--commit-on", choices=COMMIT_RULES, default="stay")
    w.add_argument("--against", choices=("naive", "magent2"), default="naive",
                   help="the baseline: a per-agent Python loop, or MAgent2's C++ gridworld "
                        "alternating with ours on one pinned core (the `bench` extra)")
    w.add_argument("--repeats", type=positive_int, default=None,
                   help="timed runs of ours (naive; default 5) or pairs (magent2; default 7)")
    w.set_defaults(func=run_world)

    lr = which.add_parser("learner", help="one update of a preset's team: samples/s, GFLOP/s vs "
                                         "plain GEMMs of the same shapes")
    lr.add_argument("--preset", default="small")
    lr.add_argument("--updates", type=positive_int, default=50, help="updates per timed round")
    lr.add_argument("--repeats", type=positive_int, default=5, help="timed rounds (median)")
    lr.add_argument("--threads", type=positive_int, default=2, help="torch threads")
    lr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a preset field, as `mapf train --set`")
    lr.set_defaults(func=run_learner)

    sc = which.add_parser("scaling", help="world, acting and update time against agents and "
                                          "grid side; train --local env-steps/s against side")
    sc.add_argument("--preset", default="small")
    sc.add_argument("--out", type=Path, default=Path("bench-scaling"),
                    help="folder for scaling.json, scaling.md and scaling.png")
    sc.add_argument("--steps", type=positive_int, default=30, help="env steps per point")
    sc.add_argument("--runner-sides", type=positive_int_list, default=[16, 32, 48],
                    help="training grid sides for the train --local rate")
    sc.add_argument("--runner-seconds", type=positive_float, default=20.0)
    sc.add_argument("--threads", type=positive_int, default=2, help="torch threads")
    sc.add_argument("--quick", action="store_true", help="three points per sweep (for tests)")
    sc.set_defaults(func=run_scaling)

    r = which.add_parser("replay", help="replay service insert/sample transitions/s over zenoh "
                                        "vs the bare table")
    r.add_argument("--batch", type=positive_int, default=512, help="transitions per insert message")
    r.add_argument("--messages", type=positive_int, default=2000, help="insert messages per round")
    r.add_argument("--sample-n", type=positive_int, default=1024,
                   help="transitions per sample query")
    r.add_argument("--samples", type=positive_int, default=600, help="sample queries per round")
    r.add_argument("--in-flight", type=positive_int, default=4,
                   help="sample queries kept in flight")
    r.add_argument("--repeats", type=positive_int, default=3)
    r.set_defaults(func=run_replay)

    a = which.add_parser("averaging", help="one θ⁻ round over zenoh vs in-process averaging")
    a.add_argument("--preset", default="paper")
    a.add_argument("--workers", type=positive_int, default=8)
    a.add_argument("--slots", type=positive_int, default=700)
    a.add_argument("--rounds", type=positive_int, default=20)
    a.set_defaults(func=run_averaging)

    e = which.add_parser("e2e", help="env-steps/s of `mapf up` vs `mapf train --local`")
    e.add_argument("--preset", default="small")
    e.add_argument("--minutes", type=positive_float, default=2.0, help="length of each run")
    e.add_argument("--repeats", type=positive_int, default=1)
    e.add_argument("--agent-workers", type=positive_int, default=2)
    e.add_argument("--agent-threads", type=positive_int, default=1,
                   help="torch threads per agent worker")
    e.add_argument("--local-threads", type=positive_int, default=2,
                   help="torch threads of the in-process baseline (both cores)")
    e.set_defaults(func=run_e2e)

    v = which.add_parser("view", help="env-steps/s of one `mapf up` with a live-view page "
                                      "attached vs none (alternating windows)")
    v.add_argument("--preset", default="tiny")
    v.add_argument("--window-s", type=positive_float, default=20.0, help="length of one window")
    v.add_argument("--pairs", type=positive_int, default=5, help="(no viewer, viewer) pairs")
    v.add_argument("--warmup-s", type=positive_float, default=30.0,
                   help="seconds of training before the first window")
    v.set_defaults(func=run_view)


def _positive(args: argparse.Namespace, *names: str) -> None:
    for n in names:
        if getattr(args, n) <= 0:
            raise ValueError(f"--{n.replace('_', '-')} must be positive, got {getattr(args, n)}")


def run_world(args: argparse.Namespace) -> int:
    from mapf.bench.world import run

    repeats = args.repeats or (7 if args.against == "magent2" else 5)
    if args.against == "magent2":
        from mapf.bench.magent2_world import load_magent2

        try:
            load_magent2()
        except ImportError as err:  # an optional baseline: skipped, said so, nothing measured
            print(f"mapf bench world: skipped: {err}", file=sys.stderr)
            print(json.dumps({"against": "magent2", "skipped": str(err)}))
            return 0
    result = run(size=args.size, agents=args.agents, k=args.k, steps=args.steps, seed=args.seed,
                 commit_on=args.commit_on, against=args.against, repeats=repeats)
    print(json.dumps(result))
    return 0


def run_learner(args: argparse.Namespace) -> int:
    from mapf.bench.learner import run
    from mapf.commands.train_cmd import apply_overrides
    from mapf.learn.presets import get_preset

    cfg = apply_overrides(get_preset(args.preset), args.set)
    print(json.dumps(run(cfg, args.updates, args.repeats, args.threads)))
    return 0


def run_scaling(args: argparse.Namespace) -> int:
    from mapf.bench.scaling import AGENTS, SIDES, run, write
    from mapf.learn.presets import get_preset

    sides = args.runner_sides
    agents, grid = (AGENTS[:3], SIDES[:3]) if args.quick else (AGENTS, SIDES)
    result = run(get_preset(args.preset), args.steps, sides, args.runner_seconds, args.threads,
                 agents=agents, sides=grid)
    files = write(result, args.out)
    print(f"wrote {', '.join(str(f) for f in files)}", file=sys.stderr)
    print(json.dumps({k: result[k] for k in ("preset", "update_ms", "slopes", "max_slope")}))
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from mapf.bench.replay import run

    _positive(args, "batch", "messages", "sample_n", "samples", "in_flight", "repeats")
    print(json.dumps(run(args.batch, args.messages, args.sample_n, args.samples,
                         args.in_flight, args.repeats)))
    return 0


def run_averaging(args: argparse.Namespace) -> int:
    from mapf.bench.averaging import run
    from mapf.learn.presets import get_preset

    _positive(args, "workers", "slots", "rounds")
    get_preset(args.preset)  # an unknown preset: a clear error before anything starts
    if args.workers > args.slots:
        raise ValueError(f"--workers {args.workers} exceeds --slots {args.slots}")
    print(json.dumps(run(args.preset, args.workers, args.slots, args.rounds)))
    return 0


def run_e2e(args: argparse.Namespace) -> int:
    from mapf.bench.e2e import run
    from mapf.learn.presets import get_preset

    _positive(args, "minutes", "repeats", "agent_workers", "agent_threads", "local_threads")
    get_preset(args.preset)
    print(json.dumps(run(args.preset, args.minutes, args.repeats, args.local_threads,
                         args.agent_workers, args.agent_threads)))
    return 0


def run_view(args: argparse.Namespace) -> int:
    from mapf.bench.view import run
    from mapf.learn.presets import get_preset

    get_preset(args.preset)
    print(json.dumps(run(args.preset, args.window_s, args.pairs, args.warmup_s)))
    return 0
