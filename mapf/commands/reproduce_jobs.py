"""`mapf reproduce`: the steps of one run of the grid, each a `mapf` subprocess, each resumable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

from mapf.commands.reproduce_plan import SHAPES_FIG10, Budget, Job

ZERO_SHOT_STEPS = 500
BASELINES = ("random", "greedy", "oracle")


@dataclass
class Children:
    """The live subprocesses, so that an interrupt can stop them all."""

    procs: set[subprocess.Popen[bytes]] = field(default_factory=set)
    lock: threading.Lock = field(default_factory=threading.Lock)
    stopping: threading.Event = field(default_factory=threading.Event)

    def run(self, argv: list[str], log: Path, threads: int) -> None:
        """Run `mapf ARGV…`, its output appended to `log`; raise if it fails."""
        if self.stopping.is_set():
            raise InterruptedError("stopping")
        env = dict(os.environ)
        if threads:
            env["OMP_NUM_THREADS"] = str(threads)
        with log.open("ab") as out:
            out.write(f"$ mapf {' '.join(argv)}\n".encode())
            out.flush()
            proc = subprocess.Popen([sys.executable, "-m", "mapf.cli", *argv], stdout=out,
                                    stderr=subprocess.STDOUT, env=env)
            with self.lock:
                self.procs.add(proc)
            try:
                code = proc.wait()
            finally:
                with self.lock:
                    self.procs.discard(proc)
        if self.stopping.is_set():
            raise InterruptedError("stopping")
        if code != 0:
            raise RuntimeError(f"`mapf {argv[0]}` exited with {code}; see {log}")

    def stop(self) -> None:
        """Terminate every live child (their runs resume from their checkpoints)."""
        self.stopping.set()
        with self.lock:
            for proc in self.procs:
                proc.terminate()


def trained_minutes(run: Path) -> float:
    """Minutes a run has trained, over every resumed segment: each segment's metrics restart
    their wall clock, so the segments' last wall_s values are summed."""
    path = run / "metrics.jsonl"
    if not path.is_file():
        return 0.0
    total = last = 0.0
    for line in path.read_text().splitlines():
        try:
            wall = float(json.loads(line).get("wall_s", 0.0))
        except (ValueError, AttributeError):
            continue  # a line cut short by an interrupt
        if wall < last:
            total += last
        last = wall
    return (total + last) / 60.0


def train(job: Job, budget: Budget, job_dir: Path, children: Children) -> None:
    """Train the job's run to the budget's minutes, resuming a run an interrupt cut short."""
    done, run, log = job_dir / "trained.json", job_dir / "run", job_dir / "log.txt"
    if done.is_file():
        return
    job_dir.mkdir(parents=True, exist_ok=True)
    if (run / "checkpoint").is_dir():
        left = budget.minutes - trained_minutes(run)
        if left > 0.02:
            args = job.train_args(budget)
            minutes = args.index("--minutes")
            args[minutes + 1] = f"{left:.3f}"
            children.run(["train", *_resume_args(args), "--resume", str(run)], log,
                         budget.threads)
    else:
        children.run(["train", *job.train_args(budget), "--out", str(run)], log, budget.threads)
    done.write_text(json.dumps({"minutes": trained_minutes(run)}))


def _resume_args(args: list[str]) -> list[str]:
    """The train arguments a resumed run takes: its settings come from the run directory."""
    keep: list[str] = []
    skip = {"--preset", "--seed", "--method", "--set"}
    i = 0
    while i < len(args):
        if args[i] in skip:
            i += 2
            continue
        keep.append(args[i])
        i += 1
    return keep


def _eval_steps(job: Job, budget: Budget, job_dir: Path) -> list[tuple[Path, list[str]]]:
    """(output, `mapf eval` arguments) of every evaluation the job's run needs."""
    run = str(job_dir / "run")
    steps: list[tuple[Path, list[str]]] = [
        (job_dir / "heldout.json", ["eval", run, "--episodes", str(budget.held_out_episodes)])]
    shape_args = ["--size", str(budget.zero_shot_size), "--steps", str(ZERO_SHOT_STEPS)]
    if job.is_main(budget):
        steps.append((job_dir / "x150.json", [
            "eval", run, "--shape", "x", *shape_args, "--agents", str(budget.zero_shot_agents),
            "--episodes", str(budget.zero_shot_episodes), "--gif", str(job_dir / "x150.gif")]))
    if job.shows_shapes(budget):
        for shape in SHAPES_FIG10:
            steps.append((job_dir / f"shape-{shape}.json", [
                "eval", run, "--shape", shape, *shape_args, "--episodes", "1",
                "--gif", str(job_dir / f"shape-{shape}.gif")]))
    return steps


def job_finished(job: Job, budget: Budget, job_dir: Path) -> bool:
    """Every evaluation the job needs is written (so its run is trained too)."""
    return all(out.is_file() for out, _ in _eval_steps(job, budget, job_dir))


def evaluate(job: Job, budget: Budget, job_dir: Path, children: Children) -> None:
    """Held-out patterns at the training size (Figs. 4–8); on main runs zero-shot x (Fig. 9);
    on the MAPF-DQN main run the shapes (Fig. 10). Each output, once written, is kept."""
    for out, argv in _eval_steps(job, budget, job_dir):
        if not out.is_file():
            partial = out.with_suffix(".partial.json")
            children.run([*argv, "--json", str(partial), "--plot", str(out.with_suffix(".png"))],
                         job_dir / "log.txt", budget.threads)
            partial.replace(out)


def baseline_output(policy: str, out_dir: Path) -> Path:
    return out_dir / f"x150-{policy}.json"


def baseline(policy: str, budget: Budget, out_dir: Path, children: Children) -> None:
    """The random walk, greedy and the oracle on zero-shot x (Fig. 9's reference lines)."""
    out = baseline_output(policy, out_dir)
    if out.is_file():
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(".partial.json")
    children.run(["eval", "--policy", policy, "--shape", "x", "--size", str(budget.zero_shot_size),
                  "--agents", str(budget.zero_shot_agents), "--steps", str(ZERO_SHOT_STEPS),
                  "--k", str(budget.main_k), "--episodes", str(budget.zero_shot_episodes),
                  "--json", str(partial), "--plot", str(out.with_suffix(".png"))],
                 out_dir / "log.txt", budget.threads)
    partial.replace(out)
