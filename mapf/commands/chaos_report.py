"""`mapf chaos`'s figures: each fault with its recovery, restarts, losses and final completion."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mapf.rundir import METRICS

# Counter names (or prefixes, ending in ".") that count something lost, late or refused.
LOSS_COUNTERS = (
    "seq_gaps", "seq_stale", "seq_reordered", "producer_restarts", "missing_actions",
    "stale_acts", "duplicate_acts", "obs_resent", "steps_without_live_workers",
    "rounds_by_deadline", "rounds_superseded", "stale_weights", "transitions_discarded",
    "sample_no_reply", "target_fetch_failed", "updates_skipped", "insert_refused",
    "metrics_queue_dropped", "queue_dropped.", "rejected.",
)


def is_loss(name: str) -> bool:
    return any(name.startswith(c) if c.endswith(".") else name == c for c in LOSS_COUNTERS)


def losses(counters: dict[str, Any]) -> dict[str, Any]:
    """Loss counters of counters.json, per service and in total, over every process a service
    had (a restarted one counts from 0 again; `mapf up` keeps its predecessors' last counts)."""
    earlier: dict[str, list[dict[str, Any]]] = counters.get("mapf_up/earlier_processes", {})
    by_service: dict[str, dict[str, float]] = {}
    for name, last in counters.items():
        if name.startswith("mapf_up/") and name != "mapf_up/monitor":
            continue
        found: dict[str, float] = {}
        for c in [*earlier.get(name, []), last]:
            for key, value in flat(c):
                if is_loss(key) and value:
                    found[key] = found.get(key, 0) + value
        if found:
            by_service[name] = found
    total: dict[str, float] = {}
    for found in by_service.values():
        for key, value in found.items():
            total[key] = total.get(key, 0) + value
    return {"total": dict(sorted(total.items())), "by_service": by_service}


def flat(counters: dict[str, Any], prefix: str = "") -> Iterable[tuple[str, float]]:
    """(name, number) pairs; nested dicts (the monitor's `rejected`) as `rejected.<reason>`."""
    for key, value in counters.items():
        if isinstance(value, dict):
            yield from flat(value, f"{prefix}{key}.")
        elif isinstance(value, int | float) and not isinstance(value, bool):
            yield f"{prefix}{key}", float(value)


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def completions(run_dir: Path) -> dict[str, float] | None:
    """The final evaluation's learned completions (`random`: the held-out patterns), if it ran."""
    summary = read_json(Path(run_dir) / "eval" / "summary.json")
    if summary is None:
        return None
    return {key.removesuffix("/learned"): round(float(v["completion"]), 4)
            for key, v in summary.items() if key.endswith("/learned")}


def progress(run_dir: Path) -> tuple[int, int]:
    """(episodes, env steps) of the last complete episode line of metrics.jsonl so far."""
    episodes = env_steps = 0
    try:
        text = (Path(run_dir) / METRICS).read_text()
    except OSError:
        return 0, 0
    for line in text.splitlines(keepends=True):
        if not line.endswith("\n"):
            break  # being written
        rec = json.loads(line)
        if "env_episode" in rec:
            episodes, env_steps = int(rec["episode"]), int(rec["env_steps"])
    return episodes, env_steps


def join_faults(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """chaos.jsonl's fault, back and skipped lines, one dict per fault."""
    faults: dict[int, dict[str, Any]] = {}
    for e in events:
        rec = faults.setdefault(int(e["n"]), {"n": int(e["n"])})
        if e["event"] == "fault":
            rec.update({k: v for k, v in e.items() if k != "event"})
        elif e["event"] == "back":
            rec.update({"back_pid": e.get("pid"), "down_s": e.get("down_s"),
                        "back_at_s": e.get("back_at_s"),
                        "restarted_after_s": e.get("restarted_after_s")})
        elif e["event"] == "resumed":  # the first episode to end after the fault
            rec.update({"resumed_at_s": e.get("at_s"), "resumed_env_steps": e.get("env_steps")})
        else:
            rec.update({"skipped": e.get("reason"), "kind": e.get("kind"),
                        "target": e.get("target")})
    return [faults[n] for n in sorted(faults)]


def summary(
    run_dir: Path, events: list[dict[str, Any]], *, up_exit: int | None,
    at_last_fault: tuple[int, int] | None, settings: dict[str, Any],
) -> dict[str, Any]:
    """chaos.json: what was done, what came back, what was lost, where the run ended."""
    counters = read_json(Path(run_dir) / "logs" / "counters.json") or {}
    faults = join_faults(events)
    episodes, env_steps = progress(run_dir)
    return {
        **settings,
        "up_exit_code": up_exit,
        "faults": faults,
        "faults_done": sum(1 for f in faults if "pid" in f and "skipped" not in f),
        "faults_back": sum(1 for f in faults if f.get("down_s") is not None),
        "restarts": counters.get("mapf_up/restarts", {}).get("restarts", {}),
        "down_at_end": counters.get("mapf_up/restarts", {}).get("down_at_end", []),
        "losses": losses(counters),
        "episodes": episodes, "env_steps": env_steps,
        "episodes_at_last_fault": None if at_last_fault is None else at_last_fault[0],
        "env_steps_at_last_fault": None if at_last_fault is None else at_last_fault[1],
        "completion": completions(run_dir),
    }
