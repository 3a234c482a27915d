"""How a learned team does on fresh training draws of a size band, against the oracle.

    .venv/bin/python scripts/diagnose_training_sizes.py RUN_DIR SIDE_MIN SIDE_MAX
        [--episodes 12] [--target FILE] [--seed 5]

Each draw comes from the run's own training generator (`sample_training_episode`, sides
SIDE_MIN..SIDE_MAX) and runs for its own length under the run's world; it is played by the
learned network (RUN_DIR/average.pt, else target.pt, or FILE), by the oracle, and by the
learned network with twice the steps. Prints a JSON line per draw (completions; at the end
of the learned episode: uncommitted agents, how many see an open goal, how many stand at
the border, open goals, the searchers' next moves STAY/UP/DOWN/LEFT/RIGHT) and the means.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from mapf.commands.evaluation import default_network, load_target
from mapf.learn.evaluate import LearnedPolicy, run_episode
from mapf.learn.world_setup import sample_training_episode, world_config
from mapf.rundir import load_settings
from mapf.world.baselines import make_baseline
from mapf.world.grid import GridWorld


def end_state(world: GridWorld, moves: np.ndarray, k: int) -> dict[str, object]:
    """The searchers at the end: how many, what they see, where they stand, their next move."""
    searchers = np.flatnonzero(~world.committed)
    open_goals = world.open_goals()
    pos = world.positions[searchers]
    in_view = sum(bool(open_goals[max(0, r - k):r + k + 1, max(0, c - k):c + k + 1].any())
                  for r, c in pos)
    border = (pos[:, 0] == 0) | (pos[:, 0] == world.height - 1) | (pos[:, 1] == 0) | (
        pos[:, 1] == world.width - 1)
    return {"uncommitted": int(searchers.size), "open_goal_in_view": int(in_view),
            "at_border": int(border.sum()), "open_goals": int(open_goals.sum()),
            "next_moves": np.bincount(moves[searchers], minlength=5).tolist()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("side_min", type=int)
    ap.add_argument("side_max", type=int)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--target", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    cfg = load_settings(args.run_dir).model_copy(
        update={"size_min": args.side_min, "size_max": args.side_max})
    flat, spec, _ = load_target(args.run_dir, args.target or default_network(args.run_dir))
    rng = np.random.default_rng(args.seed)
    scores: dict[str, list[float]] = {}  # completion per policy, for the means
    for i in range(args.episodes):
        layout = sample_training_episode(cfg, rng)
        row: dict[str, object] = {"side": layout.goals.shape[0], "goals": int(layout.goals.sum()),
                                  "agents": layout.n_agents, "steps": layout.max_steps}
        for name, steps in (("learned", layout.max_steps), ("oracle", layout.max_steps),
                            ("learned_2x_steps", 2 * layout.max_steps)):
            world = GridWorld(world_config(cfg, steps), seed=i)
            policy = make_baseline("oracle", seed=0) if name == "oracle" else LearnedPolicy(
                flat, spec)
            result = run_episode(world, layout.goals, policy, steps, n_agents=layout.n_agents)
            row[name] = round(result.completion, 3)
            scores.setdefault(name, []).append(result.completion)
            if name == "learned":
                row.update(end_state(world, policy.act(world, world.observe()), cfg.k))
        print(json.dumps(row), flush=True)
    means = {key: round(statistics.fmean(values), 3) for key, values in scores.items()}
    print(json.dumps({"means": means}))


if __name__ == "__main__":
    main()
