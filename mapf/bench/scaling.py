"""How the costs grow: world step, acting and update time against agents and grid side, and
the in-process runner's env-steps/s against the training grid side (`mapf bench scaling`)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mapf.bench.learner import median_seconds, random_replay
from mapf.bench.world import random_goals
from mapf.learn.presets import TrainConfig
from mapf.learn.runner import LocalRunner, net_spec
from mapf.learn.team import SlotTeam
from mapf.learn.world_setup import world_config
from mapf.world.grid import N_ACTIONS, GridWorld

AGENTS = (100, 200, 400, 550, 800, 1200, 1669)  # on a 150 × 150 grid
SIDES = (24, 48, 96, 150, 200, 300)  # at the density of `x` at 150 (550 agents)
DENSITY = 550 / 150**2


def _world_and_acting(cfg: TrainConfig, team: SlotTeam, side: int, agents: int,
                      steps: int, seed: int) -> dict[str, float]:
    """Seconds per env step of the preset's world (step + observe) and of acting for every
    uncommitted body, at `agents` random-moving agents on a `side` grid."""
    rng = np.random.default_rng(seed)
    world = GridWorld(world_config(cfg, max_steps=10 * steps), seed=seed)
    goals = random_goals(rng, side, agents)
    actions = rng.integers(0, N_ACTIONS, size=(steps, agents))
    obs = world.reset(goals)
    slots = np.arange(agents) % team.n_slots
    t_world = t_act = 0.0
    for a in actions:
        t0 = time.perf_counter()
        team.act(slots, obs.spatial, obs.features, 0.1, rng)
        t1 = time.perf_counter()
        obs = world.step(a).obs
        t_act, t_world = t_act + t1 - t0, t_world + time.perf_counter() - t1
    return {"world_ms": 1e3 * t_world / steps, "act_ms": 1e3 * t_act / steps,
            "world_agent_steps_per_s": agents * steps / t_world}


def _runner_rate(cfg: TrainConfig, side: int, seconds: float) -> dict[str, float]:
    """env-steps/s and agent-steps/s of `train --local` with every episode at `side`."""
    fixed = cfg.model_copy(update={"size_min": side, "size_max": side, "min_replay": 256})
    runner = LocalRunner(fixed)
    runner.run_episode()  # the replay gate opens, caches warm
    steps0, t0, agent_steps = runner.env_steps, time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        done = runner.run_episode()
        agent_steps += done["agents"] * done["steps"]
    dt = time.perf_counter() - t0
    return {"side": side, "env_steps_per_s": (runner.env_steps - steps0) / dt,
            "agent_steps_per_s": agent_steps / dt}


def log_slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of log y on log x: 1 = linear growth, 2 = quadratic."""
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


def run(cfg: TrainConfig, steps: int, runner_sides: list[int], runner_s: float, threads: int,
        agents: tuple[int, ...] = AGENTS, sides: tuple[int, ...] = SIDES) -> dict[str, Any]:
    """Every sweep; `slopes` = how each cost grows with agents (log-log, 1 = linear)."""
    torch.set_num_threads(threads)
    team = SlotTeam(cfg, net_spec(cfg), cfg.slots)
    replay = random_replay(cfg, 4 * team.batch_transitions, np.random.default_rng(0))
    batch = team.batch_transitions
    update_ms = 1e3 * median_seconds(lambda: team.train(replay.sample(batch)), 3, 10)
    by_agents = [{"side": 150, "agents": n, **_world_and_acting(cfg, team, 150, n, steps, 0)}
                 for n in agents]
    by_side = []
    for side in sides:
        n = max(1, round(DENSITY * side * side))
        by_side.append({"side": side, "agents": n,
                        **_world_and_acting(cfg, team, side, n, steps, 0)})
    runner = [_runner_rate(cfg, side, runner_s) for side in runner_sides]
    xs = [float(r["agents"]) for r in by_agents]
    slopes = {key: log_slope(xs, [r[key] for r in by_agents]) for key in ("world_ms", "act_ms")}
    return {"preset": cfg.name, "threads": threads, "steps": steps, "update_ms": update_ms,
            "by_agents": by_agents, "by_side": by_side, "runner": runner, "slopes": slopes,
            "max_slope": max(slopes.values())}


def write(result: dict[str, Any], out: Path) -> list[Path]:
    """scaling.json, scaling.md (the tables) and scaling.png (the plot) in `out`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = [f"# How the costs grow (`{result['preset']}`, {result['threads']} torch threads)", "",
             f"One update of the team: {result['update_ms']:.2f} ms, whatever the agent count "
             f"(its batch is fixed). Growth with agents, log-log slope (1 = linear): "
             + ", ".join(f"{k} {v:.2f}" for k, v in result["slopes"].items()), "",
             "| side | agents | world ms/step | world agent-steps/s | acting ms/step |",
             "|---|---|---|---|---|"]
    for row in result["by_agents"] + result["by_side"]:
        lines.append(f"| {row['side']} | {row['agents']} | {row['world_ms']:.2f} | "
                     f"{row['world_agent_steps_per_s'] / 1e6:.2f} M | {row['act_ms']:.2f} |")
    lines += ["", "| training side | env-steps/s | agent-steps/s |", "|---|---|---|"]
    lines += [f"| {r['side']} | {r['env_steps_per_s']:.1f} | {r['agent_steps_per_s']:.0f} |"
              for r in result["runner"]]
    (out / "scaling.md").write_text("\n".join(lines) + "\n")
    _plot(result, out / "scaling.png")
    return [out / "scaling.json", out / "scaling.md", out / "scaling.png"]


def _plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, rows, key, label in ((axes[0], result["by_agents"], "agents", "agents (150 × 150)"),
                                 (axes[1], result["by_side"], "side", "grid side (x's density)")):
        x = [r[key] for r in rows]
        ax.loglog(x, [r["world_ms"] for r in rows], "o-", label="world step + observe")
        ax.loglog(x, [r["act_ms"] for r in rows], "s-", label="acting (all bodies)")
        ax.loglog(x, [result["update_ms"]] * len(x), "--", label="one update")
        lo, hi, ref = min(x), max(x), rows[0]["world_ms"]
        power = 1 if key == "agents" else 2  # agents grow as side² in the side sweep
        ax.loglog([lo, hi], [ref, ref * (hi / lo) ** power], ":", color="grey",
                  label="linear in agents")
        ax.set_xlabel(label)
        ax.xaxis.set_major_formatter(ticker.ScalarFormatter())
        ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_ylabel("ms per env step")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    runner = result["runner"]
    axes[2].plot([r["side"] for r in runner], [r["env_steps_per_s"] for r in runner], "o-")
    axes[2].set_xlabel("training grid side (train --local)")
    axes[2].set_ylabel("env steps / s")
    axes[2].grid(True, alpha=0.3)
    fig.suptitle(f"mapf bench scaling ({result['preset']}, {result['threads']} threads)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
