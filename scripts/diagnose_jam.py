"""Where a learned team stands at the end of a zero-shot episode: sealed goals, jams, views.

    .venv/bin/python scripts/diagnose_jam.py RUN_DIR SHAPE [--target FILE] [--size 150]
        [--agents N] [--steps 500] [--seed 0]

Prints one JSON line: completion; uncommitted agents; open goals sealed off (in a region of
free cells with no uncommitted agent) and short of agents (more open goals in a region than
uncommitted agents there); the uncommitted agents' path distance to the nearest
open goal (quartiles); how many stand at the border, see an open goal, and what θ⁻ would
have them do next (STAY, UP, DOWN, LEFT, RIGHT).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage

from mapf.learn.evaluate import LearnedPolicy, run_episode
from mapf.learn.runner import net_spec
from mapf.learn.world_setup import view_fields
from mapf.rundir import load_settings
from mapf.world.grid import GridWorld, WorldConfig
from mapf.world.seal import grid_distance
from mapf.world.shapes import shape_mask


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("shape")
    p.add_argument("--target", type=Path, help="θ⁻ file (default RUN_DIR/target.pt)")
    p.add_argument("--size", type=int, default=150)
    p.add_argument("--agents", type=int, help="bodies (default one per goal)")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    cfg = load_settings(a.run_dir)
    flat = torch.load(a.target or a.run_dir / "target.pt")["flat"]
    policy = LearnedPolicy(flat, net_spec(cfg))
    goals = shape_mask(a.shape, a.size, a.size)
    world = GridWorld(WorldConfig(k=cfg.k, max_steps=a.steps, commit_on=cfg.commit_on,
                                  **view_fields(cfg)), seed=a.seed)
    result = run_episode(world, goals, policy, a.steps, n_agents=a.agents)

    pos, done = world.positions, world.committed
    free = ~world.blocked_for_good()
    open_goals = world.open_goals()
    labels, count = ndimage.label(free)
    live = np.flatnonzero(~done)
    agents_in = np.bincount(labels[pos[live, 0], pos[live, 1]], minlength=count + 1)
    goals_in = np.bincount(labels[open_goals], minlength=count + 1)
    dist = grid_distance(open_goals, free)[pos[live, 0], pos[live, 1]]
    k, last = cfg.k, a.size - 1
    in_view = [bool(open_goals[max(0, r - k):r + k + 1, max(0, c - k):c + k + 1].any())
               for r, c in pos[live]]
    border = (pos[live] == 0) | (pos[live] == last)
    nxt = policy.act(world, world.observe())[live]
    print(json.dumps({
        "shape": a.shape, "completion": round(result.completion, 3),
        "uncommitted": int(live.size), "open_goals": int(open_goals.sum()),
        "sealed_off": int(goals_in[agents_in == 0].sum()),
        # Walled out: open goals beyond what the uncommitted agents of their region can fill.
        "short_of_agents": int(np.maximum(goals_in - agents_in, 0)[1:].sum()),
        "path_to_open_goal_quartiles": np.percentile(dist, [25, 50, 75]).tolist()
        if live.size else [],
        "at_border": int(border.any(axis=1).sum()), "open_goal_in_view": int(sum(in_view)),
        "next_action_counts": np.bincount(nxt, minlength=5).tolist(),
    }))


if __name__ == "__main__":
    main()
