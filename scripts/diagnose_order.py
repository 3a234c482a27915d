"""How a learned team's shapes hold up with scale, and how often it commits out of fill order.

    .venv/bin/python scripts/diagnose_order.py RUN_DIR [--target FILE] [--shapes mandala,house]
        [--sizes 40,60,90,150] [--steps 500] [--seed 0]

One JSON line per shape and side: completion after `--steps` (one agent per goal), commits
in the oracle's fill order and out of it (`seal.FillOrder`: a goal that was still the only
way in to deeper open goals), and how many of those came in the first 10 steps. The order is
judged as the fill-order penalty judges it in training (under `stay`, the only rule it
exists for); the policy never sees the judgement.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from mapf.learn.evaluate import LearnedPolicy
from mapf.learn.runner import net_spec
from mapf.learn.world_setup import view_fields
from mapf.rundir import load_settings
from mapf.world.grid import GridWorld, WorldConfig
from mapf.world.shapes import shape_mask

PROBE = 1000.0  # the fill-order penalty used as a probe: a commit paid below 0 was out of order


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--target", type=Path,
                   help="θ⁻ file (default RUN_DIR/average.pt, else target.pt)")
    p.add_argument("--shapes", default="mandala,house,dolphin")
    p.add_argument("--sizes", default="40,60,90,150")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    cfg = load_settings(a.run_dir)
    target = a.target or next(f for f in (a.run_dir / "average.pt", a.run_dir / "target.pt")
                              if f.is_file())
    policy = LearnedPolicy(torch.load(target)["flat"], net_spec(cfg))
    for shape in a.shapes.split(","):
        for size in (int(s) for s in a.sizes.split(",")):
            goals = shape_mask(shape, size, size)
            world = GridWorld(WorldConfig(k=cfg.k, max_steps=a.steps, commit_on=cfg.commit_on,
                                          fill_order_penalty=PROBE, **view_fields(cfg)),
                              seed=a.seed)
            obs = world.reset(goals, n_agents=int(goals.sum()))
            policy.reset(world)
            in_order = out_of_order = early = 0
            for t in range(a.steps):
                step = world.step(policy.act(world, obs))
                obs = step.obs
                paid = step.rewards[np.flatnonzero(step.newly_committed)]
                bad = int((paid < 0).sum())
                out_of_order += bad
                in_order += paid.size - bad
                early += bad if t < 10 else 0
                if step.done:
                    break
            print(json.dumps({
                "shape": shape, "size": size, "goals": int(goals.sum()),
                "completion": round(world.completion(), 3), "commits_in_order": in_order,
                "commits_out_of_order": out_of_order, "out_of_order_first_10_steps": early,
            }), flush=True)


if __name__ == "__main__":
    main()
