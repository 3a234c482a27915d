"""`mapf reproduce`: train and evaluate the paper's grid, resumably, and write DIR/RESULTS.md."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path
from types import FrameType
from typing import Any

from mapf.commands.argtypes import positive_int
from mapf.commands.reproduce_jobs import (
    BASELINES,
    Children,
    baseline,
    baseline_output,
    evaluate,
    job_finished,
    train,
)
from mapf.commands.reproduce_plan import BUDGETS, Budget, Job, get_budget, plan
from mapf.commands.reproduce_report import write_results


def add_parser(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="the paper's figures: methods × k, teams, ablations, "
                                         "zero-shot shapes -> DIR/RESULTS.md (resumable)")
    p.add_argument("--budget", choices=sorted(BUDGETS), default="small",
                   help="small: 29 runs of 5 min, ≤ 2 h on 2 CPU cores; paper: the paper's "
                        "settings, for a GPU; smoke: seconds, for tests")
    p.add_argument("--out", type=Path, default=None,
                   help="results directory (default results/reproduce-BUDGET); run the same "
                        "command again to resume it")
    p.add_argument("--parallel", type=positive_int, default=None,
                   help="runs side by side (default: the budget's)")
    p.set_defaults(func=run)


State = dict[str, Any]


def _load_state(out: Path, budget: Budget) -> State:
    """DIR/state.json: the budget the directory belongs to, and wall seconds spent so far."""
    path = out / "state.json"
    if not path.is_file():
        return {"budget": budget.name, "wall_s": 0.0}
    state: State = json.loads(path.read_text())
    if state.get("budget") != budget.name:
        raise ValueError(f"{out} holds a --budget {state.get('budget')} grid; give another --out")
    return state


Task = tuple[str, Callable[[], None], Callable[[], bool]]  # label, work, whether it is done


def _tasks(budget: Budget, out: Path, children: Children) -> list[Task]:
    """Per run of the grid, then per baseline: what the pool works through."""
    def job_task(job: Job) -> Task:
        job_dir = out / "runs" / job.name

        def work() -> None:
            train(job, budget, job_dir, children)
            evaluate(job, budget, job_dir, children)
        return job.name, work, lambda: job_finished(job, budget, job_dir)

    def baseline_task(policy: str) -> Task:
        base = out / "baselines"
        return (f"baseline {policy}", lambda: baseline(policy, budget, base, children),
                lambda: baseline_output(policy, base).is_file())

    return [job_task(job) for job in plan(budget)] + [baseline_task(p) for p in BASELINES]


def run(args: argparse.Namespace) -> int:
    budget = get_budget(args.budget)
    out: Path = args.out or Path("results") / f"reproduce-{budget.name}"
    out.mkdir(parents=True, exist_ok=True)
    state = _load_state(out, budget)
    children = Children()
    tasks = _tasks(budget, out, children)
    todo = [(label, work) for label, work, finished in tasks if not finished()]
    parallel = args.parallel or budget.parallel
    print(f"mapf reproduce --budget {budget.name}: {len(tasks)} tasks ({len(todo)} to do), "
          f"{parallel} side by side, into {out}", file=sys.stderr, flush=True)

    def on_signal(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_signal)
    started = time.monotonic()
    failed: list[str] = []
    done = len(tasks) - len(todo)
    pool = ThreadPoolExecutor(max_workers=parallel)
    try:
        running: dict[Future[None], tuple[str, float]] = {}
        queue = list(todo)
        while queue or running:
            while queue and len(running) < parallel:
                label, work = queue.pop(0)
                running[pool.submit(work)] = (label, time.monotonic())
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for future in finished:
                label, since = running.pop(future)
                error = future.exception()
                if error is not None:
                    failed.append(label)
                    print(f"  {label}: failed: {error}", file=sys.stderr, flush=True)
                done += 1
                _progress(done, len(tasks), label, since, started, parallel, budget)
            _save_state(out, state, started)
    except KeyboardInterrupt:  # stop the children first: the pool's threads wait on them
        children.stop()
        pool.shutdown(wait=True, cancel_futures=True)
        print("interrupted: run the same command again to resume", file=sys.stderr)
        _save_state(out, state, started)
        write_results(out, budget)
        return 130
    pool.shutdown()
    _save_state(out, state, started)
    page = write_results(out, budget)
    print(f"results: {page}" + (f" ({len(failed)} failed: {', '.join(failed)})" if failed else ""))
    return 1 if failed else 0


def _save_state(out: Path, state: State, started: float) -> None:
    saved = {**state, "wall_s": state["wall_s"] + time.monotonic() - started}
    (out / "state.json").write_text(json.dumps(saved))


def _progress(done: int, total: int, label: str, since: float, started: float, parallel: int,
              budget: Budget) -> None:
    """One line per finished task: a bar, the count, how long it took, a rough time left."""
    width = 30
    filled = width * done // max(total, 1)
    took = (time.monotonic() - since) / 60
    left = (total - done) * (budget.minutes + 1.0) / parallel
    print(f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label} ({took:.1f} min); "
          f"{(time.monotonic() - started) / 60:.0f} min so far, about {left:.0f} min left",
          file=sys.stderr, flush=True)
