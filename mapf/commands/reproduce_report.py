"""`mapf reproduce`: RESULTS.md from the grid's JSON files, every table beside its PNG."""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mapf.commands import reproduce_plots as plots
from mapf.commands.reproduce_jobs import BASELINES, baseline_output
from mapf.commands.reproduce_plan import (
    ABLATIONS,
    METHODS,
    PAPER_X150,
    SHAPES_FIG10,
    Budget,
    Job,
    plan,
)
from mapf.world.render import plot_completion

Result = dict[str, Any]


def _read(path: Path) -> Result | None:
    try:
        data: Result = json.loads(path.read_text())
        return data
    except (OSError, ValueError):
        return None


class Grid:
    """The grid's results as written so far: a job's held-out and zero-shot summaries."""

    def __init__(self, out: Path, budget: Budget) -> None:
        self.out, self.budget = out, budget
        self.jobs = plan(budget)

    def _seeds(self, file: str, **match: Any) -> list[Result]:
        """The `file` results of every seed of the job with these fields."""
        found = []
        for job in self.jobs:
            if all(getattr(job, key) == value for key, value in match.items()):
                data = _read(self.out / "runs" / job.name / file)
                if data is not None:
                    found.append(data)
        return found

    def value(self, file: str, key: str, **match: Any) -> float | None:
        """Mean over seeds of `key` in the matching jobs' `file`; None while none has it."""
        values = [float(r[key]) for r in self._seeds(file, **match) if r.get(key) is not None]
        return statistics.fmean(values) if values else None

    def spread(self, file: str, key: str, **match: Any) -> str:
        """'mean' or 'mean (min–max)' over seeds, '—' while missing."""
        values = [float(r[key]) for r in self._seeds(file, **match) if r.get(key) is not None]
        if not values:
            return "—"
        mean = f"{statistics.fmean(values):.3f}"
        return mean if len(values) == 1 else f"{mean} ({min(values):.3f}–{max(values):.3f})"

    def episodes(self, file: str, key: str, **match: Any) -> list[float]:
        return [float(v) for r in self._seeds(file, **match) for v in r.get(key, [])]

    def curve(self, file: str, **match: Any) -> list[float]:
        runs = [r["curve"] for r in self._seeds(file, **match) if r.get("curve")]
        return [statistics.fmean(col) for col in zip(*runs, strict=False)] if runs else []


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _fmt(v: float | None, digits: int = 3) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _series(grid: Grid, key: str, over: str, values: Sequence[int],
            lines: dict[str, dict[str, Any]]) -> dict[str, dict[int, float]]:
    out: dict[str, dict[int, float]] = {}
    for label, match in lines.items():
        pts = {x: grid.value("heldout.json", key, **{**match, over: x}) for x in values}
        out[label] = {x: v for x, v in pts.items() if v is not None}
    return out


def _fig4(grid: Grid, b: Budget) -> list[str]:
    lines = {m: {"method": m, "teams": 1, "ablation": None} for m in METHODS}
    plots.line_panels(grid.out / "fig4.png", "view depth k", {
        "success rate (held out)": _series(grid, "success", "k", b.ks, lines),
        "reward per agent": _series(grid, "reward_per_agent", "k", b.ks, lines)})
    rows = [[str(k)] + [grid.spread("heldout.json", key, method=m, k=k, teams=1, ablation=None)
                        for m in METHODS for key in ("success", "reward_per_agent")]
            for k in b.ks]
    head = ["k"] + [f"{m} {w}" for m in METHODS for w in ("success", "reward")]
    return ["## Fig. 4: success rate and reward per view depth", "",
            f"Held-out random patterns at the training size ({b.held_out_episodes} episodes a "
            "run); the centralised lead net needs k ≥ 2, as in the paper.", "",
            *_table(head, rows), "", "![Fig. 4](fig4.png)", ""]


def _teams(grid: Grid, b: Budget) -> list[str]:
    k0, k1 = b.team_ks[0], b.team_ks[-1]
    match = {"method": "mapf-dqn", "ablation": None}
    at = {f"k = {k}": {**match, "k": k} for k in b.team_ks}
    reward = _series(grid, "reward_per_agent", "teams", b.teams, at)
    success = _series(grid, "success", "teams", b.teams, at)
    plots.line_panels(grid.out / "fig5.png", "teams", {f"reward per agent, k = {k0}":
                                                       {f"k = {k0}": reward[f"k = {k0}"]}})
    plots.line_panels(grid.out / "fig6.png", "teams", {f"success rate, k = {k0}":
                                                       {f"k = {k0}": success[f"k = {k0}"]}})
    plots.line_panels(grid.out / "fig8.png", "teams", {f"success rate, k = {k1}":
                                                       {f"k = {k1}": success[f"k = {k1}"]}})
    samples = {t: grid.episodes("heldout.json", "episode_rewards", teams=t, k=k0, **match)
               for t in b.teams}
    plots.distributions(grid.out / "fig7.png", samples, "teams")
    rows = []
    for t in b.teams:
        cells = [grid.spread("heldout.json", key, teams=t, k=k, **match)
                 for k in b.team_ks for key in ("success", "reward_per_agent", "completion")]
        eps = samples[t]
        quart = statistics.quantiles(eps, n=4) if len(eps) >= 2 else []
        dist = f"{statistics.median(eps):.2f} [{quart[0]:.2f}, {quart[2]:.2f}]" if quart else "—"
        rows.append([str(t), *cells, dist])
    head = ["teams"] + [f"k={k} {w}" for k in b.team_ks for w in ("success", "reward",
                                                                   "completion")]
    return ["## Figs. 5–8: one to five teams (MAPF-DQN)", "",
            "Each team has its own replay table and θ⁻; the pattern is split among the teams "
            "and so are the bodies. Fig. 7's column: median reward per agent per episode "
            f"[quartiles], k = {k0}.", "",
            *_table([*head, f"Fig. 7 reward, k={k0}"], rows), "",
            "![Fig. 5](fig5.png) ![Fig. 6](fig6.png)", "",
            "![Fig. 7](fig7.png) ![Fig. 8](fig8.png)", ""]


def _fig9(grid: Grid, b: Budget) -> list[str]:
    main = {"k": b.main_k, "teams": 1, "ablation": None}
    lines = {m: grid.curve("x150.json", method=m, **main) for m in METHODS}
    rows = [[m, grid.spread("x150.json", "completion", method=m, **main),
             _fmt(grid.value("x150.json", "steps_to_85", method=m, **main), 0),
             _fmt(PAPER_X150.get(m), 2)] for m in METHODS]
    for policy in BASELINES:
        data = _read(baseline_output(policy, grid.out / "baselines"))
        if data is not None:
            lines[policy] = data.get("curve", [])
        rows.append([policy, _fmt(data["completion"] if data else None),
                     _fmt(data.get("steps_to_85") if data else None, 0), "—"])
    size = b.zero_shot_size
    plot_completion({k: v for k, v in lines.items() if v}, grid.out / "fig9.png",
                    f"x, {size}×{size}, {b.zero_shot_agents} agents")
    gifs = " ".join(f"[{m}](runs/{Job(m, b.main_k, seed=b.seeds[0]).name}/x150.gif)"
                    for m in METHODS)
    return [f"## Fig. 9: zero-shot x at {size}×{size} with {b.zero_shot_agents} agents", "",
            f"500 steps, {b.zero_shot_episodes} seeded episodes a run, k = {b.main_k}; the "
            "paper's figures from its text.", "",
            *_table(["policy", "completion", "steps to 85 %", "paper"], rows), "",
            "![Fig. 9](fig9.png)", "", f"GIFs: {gifs}", ""]


def _fig10(grid: Grid, b: Budget) -> list[str]:
    job = Job("mapf-dqn", b.main_k, seed=b.seeds[0])
    rows, images = [], []
    for shape in SHAPES_FIG10:
        data = _read(grid.out / "runs" / job.name / f"shape-{shape}.json")
        rows.append([shape, _fmt(data["completion"] if data else None),
                     _fmt(data["agents"] if data else None, 0)])
        gif = grid.out / "runs" / job.name / f"shape-{shape}.gif"
        if plots.last_frame(gif, grid.out / f"fig10-{shape}.png"):
            images.append(f"[![{shape}](fig10-{shape}.png)](runs/{job.name}/shape-{shape}.gif)")
    return ["## Fig. 10: zero-shot shapes (MAPF-DQN)", "",
            f"{b.zero_shot_size}×{b.zero_shot_size}, one agent per goal, 500 steps, one "
            "episode; each final frame links to its GIF.", "",
            *_table(["shape", "completion", "agents"], rows), "", " ".join(images), ""]


def _ablations(grid: Grid, b: Budget) -> list[str]:
    main = {"k": b.main_k, "teams": 1}
    cases: list[tuple[str, dict[str, Any]]] = [("MAPF-DQN (all parts)",
                                                {"method": "mapf-dqn", "ablation": None})]
    cases += [(f"without {a.replace('_', ' ')}", {"method": "mapf-dqn", "ablation": a})
              for a in ABLATIONS]
    cases.append(("independent (own replay, own target)", {"method": "independent"}))

    def get(file: str, key: str, match: dict[str, Any]) -> str:
        return grid.spread(file, key, **main, **match)

    rows = [[label, get("heldout.json", "completion", m), get("heldout.json", "success", m),
             get("heldout.json", "reward_per_agent", m), get("x150.json", "completion", m)]
            for label, m in cases]
    return ["## Ablations: what each of the paper's parts adds", "",
            f"k = {b.main_k}, the same budget each; held out at the training size, and "
            "zero-shot x.", "",
            *_table(["run", "held-out completion", "success", "reward", "x completion"], rows),
            ""]


def _machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_results(out: Path, budget: Budget) -> Path:
    """Write out/RESULTS.md (and its PNGs) from whatever the grid has produced so far."""
    grid = Grid(out, budget)
    state = _read(out / "state.json") or {}
    finished = sum((out / "runs" / j.name / "heldout.json").is_file() for j in grid.jobs)
    lines = [f"# MAPF-DQN against the paper (`mapf reproduce --budget {budget.name}`)", "",
             f"Written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit "
             f"{_commit()}, on {_machine()}; {finished} of {len(grid.jobs)} runs evaluated, "
             f"{float(state.get('wall_s', 0.0)) / 3600:.2f} h of wall time. Each run trains "
             f"{budget.minutes:g} minutes (`--preset {budget.preset}`, seeds "
             f"{', '.join(map(str, budget.seeds))}, {budget.parallel} side by side, "
             f"{budget.threads or 'default'} thread(s) each); '—' is a run not yet done. "
             "A figure with several seeds shows the mean (min–max).", ""]
    for part in (_fig4, _teams, _fig9, _fig10, _ablations):
        lines += part(grid, budget)
    page = out / "RESULTS.md"
    page.write_text("\n".join(lines))
    return page
