"""`mapf compare RUN_A RUN_B`: two runs' training completion at the same env steps."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from mapf.commands.argtypes import positive_int
from mapf.rundir import METRICS, read_metrics


def add_parser(sub: Any) -> None:
    p = sub.add_parser("compare", help="two runs' completion at matched env steps "
                                       "(e.g. mapf up against train --local)")
    p.add_argument("run_a", type=Path)
    p.add_argument("run_b", type=Path)
    p.add_argument("--window", type=positive_int, default=50,
                   help="episodes in the moving mean of training completion (default 50)")
    p.add_argument("--points", type=positive_int, default=10,
                   help="matched env-step points (default 10)")
    p.set_defaults(func=run)


def curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, completion) of every training episode of a run, in order."""
    recs = [r for r in read_metrics(run_dir) if "completion" in r and "env_steps" in r]
    if not recs:
        raise ValueError(f"{run_dir / METRICS}: no episode records")
    return (np.array([r["env_steps"] for r in recs], dtype=np.int64),
            np.array([r["completion"] for r in recs], dtype=np.float64))


def moving_at(steps: np.ndarray, values: np.ndarray, at: int, window: int) -> float:
    """Mean of the last `window` episodes that ended at or before env step `at`."""
    end = int(np.searchsorted(steps, at, side="right"))
    return float(values[max(0, end - window):end].mean()) if end else float("nan")


def compare(a: Path, b: Path, window: int, points: int) -> dict[str, Any]:
    """Moving-mean completion of both runs at `points` env steps both runs reached."""
    sa, ca = curve(a)
    sb, cb = curve(b)
    last = int(min(sa[-1], sb[-1]))
    first = int(max(sa[min(window, len(sa)) - 1], sb[min(window, len(sb)) - 1]))
    at = np.unique(np.linspace(min(first, last), last, points).astype(np.int64))
    rows = [{"env_steps": int(s), "a": moving_at(sa, ca, int(s), window),
             "b": moving_at(sb, cb, int(s), window)} for s in at]
    diffs = [abs(r["a"] - r["b"]) for r in rows]
    return {"run_a": str(a), "run_b": str(b), "window": window, "points": rows,
            "env_steps": last, "completion_a": rows[-1]["a"], "completion_b": rows[-1]["b"],
            "final_diff": rows[-1]["b"] - rows[-1]["a"], "max_abs_diff": max(diffs)}


def run(args: argparse.Namespace) -> int:
    if args.window < 1 or args.points < 1:
        raise ValueError("--window and --points must be at least 1")
    result = compare(args.run_a, args.run_b, args.window, args.points)
    print(f"{'env steps':>10}  {'A':>6}  {'B':>6}  {'B-A':>6}")
    for r in result["points"]:
        print(f"{r['env_steps']:>10}  {r['a']:6.3f}  {r['b']:6.3f}  {r['b'] - r['a']:+6.3f}")
    print(json.dumps({k: v for k, v in result.items() if k != "points"}))
    return 0
