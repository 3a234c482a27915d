"""Where a learned team stalls on a shape: free agents and open goals at chosen steps.

    .venv/bin/python scripts/diagnose_stall.py RUN_DIR [--shape mandala] [--size 150]
        [--steps 50,150,500] [--target FILE] [--png OUT.png] [--seed 0]

One JSON line per chosen step: completion, free agents, open goals, how many of those the
views show (with staged goals: the due ones), how many of the shown ones free agents can
reach, and the commits so far on shown and on hidden goals. With --png, one panel per step:
open goals (pale: hidden, dark: shown) and the free agents (red).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy import ndimage

from mapf.commands.evaluation import make_policy
from mapf.learn.world_setup import view_fields
from mapf.rundir import load_settings
from mapf.world.grid import GridWorld, WorldConfig
from mapf.world.shapes import shape_mask


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--shape", default="mandala")
    p.add_argument("--size", type=int, default=150)
    p.add_argument("--steps", default="50,150,500")
    p.add_argument("--target", type=Path, default=None)
    p.add_argument("--png", type=Path, default=None)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    marks = sorted({int(s) for s in args.steps.split(",")})
    cfg = load_settings(args.run_dir)
    policy = make_policy("learned", args.seed, args.run_dir, cfg, args.target)
    world = GridWorld(WorldConfig(k=cfg.k, max_steps=marks[-1], commit_on=cfg.commit_on,
                                  **view_fields(cfg)), seed=args.seed)
    obs = world.reset(shape_mask(args.shape, args.size, args.size))
    policy.reset(world)
    on_shown = on_hidden = 0
    panels = []
    for t in range(1, marks[-1] + 1):
        shown_before = world.goals_in_view()
        result = world.step(policy.act(world, obs))
        obs = result.obs
        rows, cols = world.positions[result.newly_committed].T
        on_shown += int(shown_before[rows, cols].sum())
        on_hidden += int((~shown_before[rows, cols]).sum())
        if t in marks:
            open_goals = world.open_goals()
            shown = world.goals_in_view() & open_goals
            free = world.positions[~world.committed]
            labels, _ = ndimage.label(~world.blocked_for_good())
            reached = np.isin(labels, np.unique(labels[free[:, 0], free[:, 1]]))
            print(json.dumps({"step": t, "completion": round(world.completion(), 4),
                              "free_agents": len(free), "open_goals": int(open_goals.sum()),
                              "shown": int(shown.sum()), "shown_reachable":
                              int((shown & reached).sum()), "commits_on_shown": on_shown,
                              "commits_on_hidden": on_hidden}))
            panels.append((t, open_goals.copy(), shown.copy(), free.copy()))
    if args.png:
        _plot(args.png, args.shape, panels)


def _plot(path: Path, shape: str,
          panels: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 6), squeeze=False)
    for ax, (t, open_goals, shown, free) in zip(axes[0], panels, strict=True):
        ax.imshow(open_goals * 0.3 + shown * 0.7, cmap="Blues", vmin=0, vmax=1)
        ax.scatter(free[:, 1], free[:, 0], s=2, c="red")
        ax.set_title(f"{shape}, step {t}: {len(free)} free agents, {int(shown.sum())} shown")
    fig.savefig(path, dpi=80, bbox_inches="tight")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
