"""`mapf chaos`: `mapf up` on a standalone router while a seeded schedule SIGKILLs services."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mapf.commands import chaos_report
from mapf.commands.argtypes import non_negative_int, positive_float, positive_int
from mapf.commands.chaos_procs import RouterProc, Tail, service_pid, sigkill, start_up, stop_process
from mapf.commands.chaos_schedule import ROUTER, PlannedFault, make_schedule
from mapf.commands.restarts import RESTARTS
from mapf.commands.train_cmd import apply_overrides
from mapf.commands.up_cmd import ALL_UP, Stopper
from mapf.learn.presets import get_preset
from mapf.rundir import METRICS, write_json_atomic
from mapf.wire.session import free_tcp_endpoint

CHAOS_LOG, CHAOS_SUMMARY = "chaos.jsonl", "chaos.json"
POLL_S = 0.2
BACK_WAIT_S = 60.0  # longest wait for the previous fault's target before killing it again
FINISH_SLACK_S = 1200.0  # after the budget: stopping, the final evaluation (small: minutes)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("chaos", help="a `mapf up` run while services and the router are killed")
    p.add_argument("--preset", default="small", help="tiny | small | paper (default small)")
    p.add_argument("--minutes", type=positive_float, default=10.0, help="training budget")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default runs/<preset>-chaos-<time>)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="the schedule's seed, and both runs' training seed (default 0)")
    p.add_argument("--faults", type=positive_int, default=5, help="faults to inject (default 5)")
    p.add_argument("--margin-s", type=float, default=60.0,
                   help="no fault in the run's first or last this many seconds (default 60)")
    p.add_argument("--gap-s", type=float, default=20.0,
                   help="least time between two faults (default 20)")
    p.add_argument("--router-down-s", type=positive_float, default=4.0,
                   help="how long the killed router stays down (default 4)")
    p.add_argument("--agent-workers", type=positive_int, default=2)
    p.add_argument("--zenoh-mode", choices=["client", "peer"], default="client",
                   help="how the services join (default client: every message through the "
                        "router, as under compose, so a router fault reaches all of them)")
    p.add_argument("--listen", default=None,
                   help="the standalone router's endpoint (default a free loopback port)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="preset overrides for both runs, as `mapf up --set`")
    p.add_argument("--baseline", action="store_true",
                   help="then an undisturbed `mapf up` of the same length, seed and preset in "
                        "OUT/baseline, and the difference in held-out completion")
    p.add_argument("--side-by-side", action="store_true",
                   help="with --baseline: run it at the same time as the chaos run, so both "
                        "share the machine alike (the fair comparison on shared cores)")
    p.add_argument("--tolerance", type=positive_float, default=0.05,
                   help="with --baseline: exit 1 if |Δ held-out completion| exceeds it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # Everything checked before anything starts: a bad preset or --set, as `mapf up` would.
    apply_overrides(get_preset(args.preset), args.set, seed=args.seed)
    if args.side_by_side and not args.baseline:
        raise ValueError("--side-by-side runs the baseline beside the chaos run: add --baseline")
    schedule = make_schedule(args.seed, args.faults, args.minutes, args.agent_workers,
                             margin_s=args.margin_s, gap_s=args.gap_s)
    out = Path(args.out or Path("runs") / f"{args.preset}-chaos-{time.strftime('%Y%m%d-%H%M%S')}")
    if (out / CHAOS_LOG).exists():
        raise ValueError(f"--out {out}: holds an earlier chaos run ({CHAOS_LOG}); choose another")
    endpoint = args.listen or free_tcp_endpoint()
    common = ["--preset", args.preset, "--minutes", str(args.minutes), "--seed", str(args.seed),
              "--agent-workers", str(args.agent_workers), "--zenoh-mode", args.zenoh_mode,
              *[f"--set={kv}" for kv in args.set]]
    (out / "logs").mkdir(parents=True, exist_ok=True)
    settings = {"preset": args.preset, "minutes": args.minutes, "seed": args.seed,
                "zenoh_mode": args.zenoh_mode, "router": endpoint,
                "schedule": [vars(f) for f in schedule]}
    print(f"mapf chaos: {len(schedule)} faults planned in {out / CHAOS_LOG}: " + ", ".join(
        f"{f.at_s:.0f}s {f.target}" for f in schedule), flush=True)
    stopper = Stopper()
    beside = start_baseline(out / "baseline", common) if args.baseline and args.side_by_side \
        else None
    try:
        chaos = Chaos(out, schedule, RouterProc(endpoint, out / "logs" / "router.log"),
                      args.router_down_s, stopper)
        up_exit = chaos.run(["--connect", endpoint, "--restart-failed",
                             "--max-restarts", str(max(3, len(schedule))), "--out", str(out),
                             *common], args.minutes)
        report = chaos_report.summary(out, chaos.events, up_exit=up_exit,
                                      at_last_fault=chaos.at_last_fault, settings=settings)
        if beside is not None:
            report["baseline"] = baseline(out / "baseline", common, stopper, beside)
        elif args.baseline and up_exit == 0 and stopper.reason is None:
            report["baseline"] = baseline(out / "baseline", common, stopper)
        verdict = judge(report, args.tolerance if args.baseline else None)
    finally:
        if beside is not None and beside.poll() is None:  # interrupted: no orphan run
            stop_process(beside)
        stopper.restore()
    write_json_atomic(out / CHAOS_SUMMARY, report)
    print(f"mapf chaos: {describe(report)}; summary in {out / CHAOS_SUMMARY}", flush=True)
    return verdict


@dataclass
class _Killed:
    """A killed service not back yet: `mapf up`'s restarts.jsonl says when it is."""

    fault: PlannedFault
    at: float  # wall time of the kill (restarts.jsonl's clock)
    restarted: float | None = None


class Chaos:
    """Runs `mapf up` against our router and works through the schedule, counted from the
    moment every service is up (when `mapf up`'s budget starts too)."""

    def __init__(self, out: Path, schedule: list[PlannedFault], router: RouterProc,
                 router_down_s: float, stopper: Stopper) -> None:
        self.out, self.schedule, self.router = out, schedule, router
        self.router_down_s, self.stopper = router_down_s, stopper
        self.up_log = Tail(out / "logs" / "mapf_up.log")
        self.restarts = Tail(out / "logs" / RESTARTS)
        self.metrics = Tail(out / METRICS)
        self.episodes, self.env_steps = 0, 0  # the newest episode line of metrics.jsonl
        self.resuming: list[PlannedFault] = []  # faults after which no episode has ended yet
        self.events: list[dict[str, Any]] = []
        self.pending: dict[str, _Killed] = {}  # by target
        self.at_last_fault: tuple[int, int] | None = None
        self.t0, self.all_up = 0.0, False

    def run(self, up_args: list[str], minutes: float) -> int | None:
        """`mapf up`'s exit code (None if it never finished), faults done on the way."""
        self.router.start()
        try:
            up = start_up(up_args, self.up_log.path)
            try:
                if self._wait(lambda: self.all_up, None, up):
                    self.t0 = time.monotonic()
                    for f in self.schedule:
                        if not self._wait(lambda: False, self.t0 + f.at_s, up):
                            break  # mapf up ended, or we were stopped
                        self._fault(f, up)
                deadline = time.monotonic() + minutes * 60 + FINISH_SLACK_S
                self._wait(lambda: False, deadline, up)
            finally:
                rc = up.poll()
                if rc is None:
                    print("mapf chaos: stopping mapf up", file=sys.stderr, flush=True)
                    stop_process(up)
                self._pump(up)
        finally:
            self.router.stop()
        return rc

    def _wait(
        self, done: Callable[[], bool], until: float | None, up: subprocess.Popen[bytes]
    ) -> bool:
        """Echo and follow until `done()`, `until` or the end; whether `mapf up` still runs."""
        while up.poll() is None and self.stopper.reason is None:
            if done() or (until is not None and time.monotonic() >= until):
                return True
            self._pump(up)
            time.sleep(POLL_S)
        return False

    def _pump(self, up: subprocess.Popen[bytes]) -> None:
        """`mapf up`'s new output to ours; restarted targets' return into chaos.jsonl."""
        for line in self.up_log.lines():
            print(line, flush=True)
            self.all_up = self.all_up or ALL_UP in line
        ended = [r for r in self.metrics.records() if "env_episode" in r]
        if ended:
            self.episodes, self.env_steps = int(ended[-1]["episode"]), int(ended[-1]["env_steps"])
            for f in self.resuming:  # training goes on: an episode ended after the fault
                self._log("resumed", f, episode=self.episodes, env_steps=self.env_steps,
                          at_s=round(time.monotonic() - self.t0, 1))
            self.resuming = []
        for r in self.restarts.records():
            k = self.pending.get(r["id"])
            if k is None or r["time"] < k.at:
                continue  # an earlier death, or one we did not cause
            if r["event"] == "restarted":
                k.restarted = r["time"]
            elif r["event"] == "back":
                del self.pending[r["id"]]
                self._log("back", k.fault, pid=r["pid"], down_s=round(r["time"] - k.at, 2),
                          restarted_after_s=None if k.restarted is None else
                          round(k.restarted - k.at, 2),
                          back_at_s=round(time.monotonic() - self.t0, 1))

    def _fault(self, f: PlannedFault, up: subprocess.Popen[bytes]) -> None:
        self._pump(up)  # the progress at the fault is the newest episode line before it
        if f.kind == ROUTER:
            pid, killed = self.router.kill(), time.monotonic()
            self._log("fault", f, pid=pid, at_s=round(killed - self.t0, 1), **self._at())
            self._wait(lambda: False, killed + self.router_down_s, up)
            self.router.start()  # listening again: the services reconnect by themselves
            self._log("back", f, pid=self.router.pid, down_s=round(time.monotonic() - killed, 2),
                      back_at_s=round(time.monotonic() - self.t0, 1))
        else:
            if not self._wait(lambda: f.target not in self.pending,
                              time.monotonic() + BACK_WAIT_S, up) or f.target in self.pending:
                self._log("skipped", f, reason="its previous fault's target was not back")
                return
            victim = service_pid(self.out / "logs", f.target, f.kind)
            if victim is None or not sigkill(victim):
                self._log("skipped", f, reason="no running process of it found")
                return
            self.pending[f.target] = _Killed(f, time.time())
            self._log("fault", f, pid=victim, at_s=round(time.monotonic() - self.t0, 1),
                      **self._at())
        self.at_last_fault = (self.episodes, self.env_steps)
        self.resuming.append(f)

    def _at(self) -> dict[str, int]:
        return {"episode": self.episodes, "env_steps": self.env_steps}

    def _log(self, event: str, f: PlannedFault, **fields: Any) -> None:
        line = {"event": event, "n": f.n, "kind": f.kind, "target": f.target,
                "planned_s": round(f.at_s, 1), "time": round(time.time(), 3), **fields}
        self.events.append(line)
        with (self.out / CHAOS_LOG).open("a") as fh:  # one short write: whole lines only
            fh.write(json.dumps(line, sort_keys=True) + "\n")
        print(f"mapf chaos: {event} {f.n}/{len(self.schedule)}: {f.target} "
              + " ".join(f"{k}={v}" for k, v in fields.items()), flush=True)


def start_baseline(out: Path, common: list[str]) -> subprocess.Popen[bytes]:
    """The same run undisturbed, by plain `mapf up` on its own router."""
    print(f"mapf chaos: baseline run in {out}", flush=True)
    return start_up(["--listen", free_tcp_endpoint(), "--out", str(out), *common],
                    out / "logs" / "mapf_up.log")


def baseline(out: Path, common: list[str], stopper: Stopper,
             up: subprocess.Popen[bytes] | None = None) -> dict[str, Any]:
    """The baseline's figures once it is done (started here unless `up` runs it already),
    its output echoed with a prefix."""
    log = Tail(out / "logs" / "mapf_up.log")
    up = up or start_baseline(out, common)
    while up.poll() is None and stopper.reason is None:
        for line in log.lines():
            print(f"[baseline] {line}", flush=True)
        time.sleep(POLL_S)
    rc = up.poll() if up.poll() is not None else stop_process(up)
    for line in log.lines():
        print(f"[baseline] {line}", flush=True)
    counters = chaos_report.read_json(out / "logs" / "counters.json") or {}
    episodes, env_steps = chaos_report.progress(out)
    return {"out": str(out), "up_exit_code": rc, "completion": chaos_report.completions(out),
            "episodes": episodes, "env_steps": env_steps,
            "losses": chaos_report.losses(counters)["total"]}  # what a run loses undisturbed


def judge(report: dict[str, Any], tolerance: float | None) -> int:
    """0 when the run finished by itself (and, with a baseline, stayed within `tolerance`)."""
    if report["up_exit_code"] != 0:
        return 1
    if tolerance is None:
        return 0
    ours, theirs = report.get("completion") or {}, (report.get("baseline") or {}).get("completion")
    if not theirs or "random" not in ours or "random" not in theirs:
        return 1
    report["delta_heldout"] = round(ours["random"] - theirs["random"], 4)
    report["within_tolerance"] = abs(report["delta_heldout"]) <= tolerance
    return 0 if report["within_tolerance"] else 1


def describe(report: dict[str, Any]) -> str:
    total = report["losses"]["total"]
    lost = ", ".join(f"{k} {v:.0f}" for k, v in total.items()) or "none"
    text = (f"mapf up exited {report['up_exit_code']}; {report['faults_done']} faults, "
            f"{report['faults_back']} back; restarts {report['restarts']}; losses: {lost}; "
            f"completion {report['completion']}")
    if "delta_heldout" in report:
        text += f"; baseline {report['baseline']['completion']}, Δ held-out " \
                f"{report['delta_heldout']:+.4f}"
    return text
