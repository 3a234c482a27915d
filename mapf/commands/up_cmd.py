"""`mapf up`: the embedded distributed run — a router and every service as local processes."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from contextlib import ExitStack
from types import FrameType
from typing import Any

import zenoh

from mapf.commands import up_args, up_resume, up_view
from mapf.commands.final_eval import final_evaluation
from mapf.commands.launcher import STOP_WAIT_S, Child, Launcher
from mapf.commands.monitor import Monitor
from mapf.commands.progress import Progress
from mapf.commands.restarts import Restarter, RestartPolicy, env_done
from mapf.commands.targets import RunAverage, run_fraction
from mapf.commands.up_plan import TEAM, Plan, make_plan
from mapf.commands.zero_shot import ProbeClock, ZeroShotProbe
from mapf.learn.runner import net_spec
from mapf.rundir import RunDir
from mapf.wire.keys import ENV_WORKER
from mapf.wire.session import Router, SessionError, open_session
from mapf.wire.settings import ZenohSettings

START_TIMEOUT_S = 120.0  # torch imports on a loaded 2-core machine take a while
POLL_S = 0.2
CONNECT_TIMEOUT_S = 10.0
ALL_UP = "mapf up: all services up"  # `mapf chaos` starts its clock at this line


class PortTaken(ValueError):
    """The router's port is in use: `mapf` reports it and exits 2."""


def add_parser(sub: Any) -> None:
    p = sub.add_parser("up", help="distributed training on this machine: router + services")
    up_args.add_arguments(p)
    p.set_defaults(func=run)


def open_router(listen: str) -> Router:
    try:
        return Router(listen)
    except SessionError as e:
        if "in use" in str(e):
            raise PortTaken(
                f"--listen {listen}: the port is already in use (another `mapf up` or a zenoh "
                "router?); stop it or choose a free one, e.g. --listen tcp/127.0.0.1:7448"
            ) from None
        raise ValueError(f"--listen {listen}: the router cannot listen: {e}") from None


class Stopper:
    """SIGINT/SIGTERM only set a flag: the main loop stops the services in order."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self._old = [(s, signal.signal(s, self._on)) for s in (signal.SIGINT, signal.SIGTERM)]

    def _on(self, signum: int, frame: FrameType | None) -> None:
        self.reason = self.reason or signal.Signals(signum).name

    def restore(self) -> None:
        for s, old in self._old:
            signal.signal(s, old)


def run(args: argparse.Namespace) -> int:
    plan, policy = make_plan(args), up_args.restart_policy(args)
    up_view.check(args.view)
    stopper = Stopper()
    try:
        return up(plan, args.no_eval, args.minutes, stopper, args.zero_shot_every, policy,
                  view=args.view)
    finally:
        stopper.restore()


def up(
    plan: Plan, no_eval: bool, minutes: float | None, stopper: Stopper, zero_shot_every: float,
    policy: RestartPolicy | None = None, view: str | None = None,
) -> int:
    """Start, supervise, stop (always, in reverse order of starting), then evaluate."""
    with ExitStack() as stack:
        # First: a taken port or an unreachable router fails before anything is written.
        if plan.listen is not None:
            stack.callback(open_router(plan.listen).close)
        stack.callback((session := open_monitor_session(plan)).close)
        run_dir = RunDir(plan.out, plan.cfg, extra={
            "runner": "up", "device": plan.device, "run": plan.keys.run, "listen": plan.listen,
            "connect": plan.connect, "team": TEAM,
            "services": {s.id: s.service for s in plan.services},
        })
        stack.callback(run_dir.close)
        if view is not None:  # stopped last, after the services: the page shows them going
            stack.callback(up_view.start_view(view, run_dir.path, plan.connect, plan.keys.run))
        monitor = Monitor(session, plan.keys, TEAM, run_dir, plan.cfg)
        stack.callback(monitor.close)
        if plan.resume:
            resume_monitor(plan, monitor)
        launcher = Launcher(run_dir.path / "logs")
        restarter = Restarter(launcher, policy or RestartPolicy())
        stack.callback(shut_down, launcher, monitor, restarter)  # runs first, also on a crash
        average = RunAverage(plan.cfg, run_dir.path, net_spec(plan.cfg), resume=plan.resume)
        failure = supervise(plan, restarter, monitor, stopper, minutes, zero_shot_every, average)
    if failure is not None:
        print(f"mapf up: {failure}", file=sys.stderr)
        return 1
    monitor.offer_target(average, 1.0)
    target = (average.network(monitor.ensure_target()) if plan.cfg.teams == 1
              else monitor.networks())
    print(f"stopped at episode {monitor.episodes}, {int(monitor.total(ENV_WORKER, 'env_steps'))} "
          f"env steps, θ⁻ version {monitor.target_version}; run in {run_dir.path}", flush=True)
    if no_eval or monitor.episodes == 0:
        return 0
    stopper.restore()  # a second Ctrl-C may interrupt the evaluation
    try:
        print(f"evaluating {average.describe()}" if plan.cfg.teams == 1 else
              f"evaluating each of the {plan.cfg.teams} teams' own θ⁻", flush=True)
        print(json.dumps(final_evaluation(run_dir.path, target, plan.cfg)))
    except KeyboardInterrupt:
        print("mapf up: final evaluation interrupted", file=sys.stderr)
        return 130
    return 0


def open_monitor_session(plan: Plan) -> zenoh.Session:
    """Our own client session on the router; with --connect, a clear error if none answers."""
    try:
        return open_session(ZenohSettings(mode="client", connect=[plan.connect]),
                            timeout_s=CONNECT_TIMEOUT_S)
    except SessionError:
        if plan.listen is not None:
            raise
        raise ValueError(
            f"--connect {plan.connect}: no zenoh router answered there within "
            f"{CONNECT_TIMEOUT_S:.0f}s; start one (`mapf router --listen {plan.connect}`) or "
            "leave --connect out to start our own") from None


def resume_monitor(plan: Plan, monitor: Monitor) -> None:
    """The Monitor numbers episodes and counts rates on from where the run stopped."""
    at = up_resume.where_it_stopped(plan.out)
    monitor.resume_from(at.episodes, at.env_steps, at.updates)
    print(f"mapf up: resumed {plan.out} at episode {at.episodes}, env step {at.env_steps}, "
          f"θ⁻ v{max(at.target_version, 0)}", flush=True)


def supervise(
    plan: Plan, restarter: Restarter, monitor: Monitor, stopper: Stopper, minutes: float | None,
    zero_shot_every: float, average: RunAverage,
) -> str | None:
    """Start every service, wait for them, train; a failure message if a child died (and,
    with --restart-failed, could not be restarted)."""
    launcher = restarter.launcher
    for s in plan.services:
        launcher.start(s)
    where = f"router on {plan.listen}" if plan.listen else f"joined the router at {plan.connect}"
    print(f"mapf up: {where}, run {plan.keys.run!r}, "
          f"{len(plan.services)} services (logs in {launcher.log_dir})", flush=True)
    failure = wait_until_up(restarter, monitor, stopper)
    if failure is not None or stopper.reason is not None:
        return failure
    monitor.fetch_target()  # θ⁻ version 0 at once: target.pt exists from the start
    failure = train(plan, restarter, monitor, stopper, minutes, zero_shot_every, average)
    if failure is None:
        monitor.fetch_target()  # the newest θ⁻, before the averager goes
    return failure


def shut_down(launcher: Launcher, monitor: Monitor, restarter: Restarter) -> None:
    """Stop every child, then take their final metrics and record every service's counters."""
    t0 = time.monotonic()
    codes = launcher.stop_all()
    if launcher.killed:
        print(f"mapf up: {', '.join(launcher.killed)} did not exit within "
              f"{STOP_WAIT_S:.0f}s of SIGTERM; killed", file=sys.stderr)
    print(f"mapf up: {len(codes)} services stopped in {time.monotonic() - t0:.1f}s", flush=True)
    time.sleep(0.3)  # the services' last metrics, published as they closed, are in flight
    monitor.poll()
    restarts = restarter.summary() if restarter.policy.enabled else None
    monitor.write_counters(launcher.log_dir / "counters.json", exit_codes=codes, restarts=restarts)


def wait_until_up(restarter: Restarter, monitor: Monitor, stopper: Stopper) -> str | None:
    """Wait for every service's liveliness token; a failure message if one died or none came."""
    launcher = restarter.launcher
    want = {c.name for c in launcher.children}
    deadline = time.monotonic() + START_TIMEOUT_S
    t0 = time.monotonic()
    while stopper.reason is None:
        # An env worker that exits 0 at once is done: a resumed run already at its episodes.
        done = {c.name for c in launcher.exited() if env_done(c)}
        alive = monitor.alive_ids()
        failure = restarter.check(monitor.alive_since)
        if failure is not None:
            return failure
        missing = want - done - alive
        if not missing:
            print(f"{ALL_UP} in {time.monotonic() - t0:.1f}s", flush=True)
            return None
        if time.monotonic() >= deadline:
            return f"{', '.join(sorted(missing))} not up after {START_TIMEOUT_S:.0f}s (see logs)"
        time.sleep(POLL_S)
    return None


def train(
    plan: Plan, restarter: Restarter, monitor: Monitor, stopper: Stopper, minutes: float | None,
    zero_shot_every: float, average: RunAverage,
) -> str | None:
    """Progress until the budget, the episodes, a signal or ctl/stop; a message on a crash.
    The zero-shot probe runs here, on the newest θ⁻, every `zero_shot_every` minutes; each
    new θ⁻ is offered to the tail average θ̄ (average.pt, saved as it grows)."""
    monitor.start_clock()
    start = time.monotonic()
    deadline = start + minutes * 60 if minutes else None
    probe, clock = ZeroShotProbe(), ProbeClock(zero_shot_every, start)
    progress = Progress(total=plan.cfg.episodes, start=monitor.episodes)
    reason: str | None = None
    try:
        while reason is None:
            for rec in monitor.poll():
                progress.update(rec)
            monitor.offer_target(average, run_fraction(time.monotonic() - start, minutes,
                                                       monitor.episodes, plan.cfg.episodes))
            monitor.alive_ids()  # token times: when a restarted service is back
            failure = restarter.check(monitor.alive_since)
            if failure is not None:
                return failure
            # Looked up each time: a restarted env worker is a new Child.
            envs = [c for c in restarter.launcher.children if c.spec.service == ENV_WORKER]
            reason = stop_reason(plan, monitor, stopper, deadline, envs)
            if reason is None and clock.due(time.monotonic()):
                log_probe(monitor, probe, start)
            if reason is None:
                time.sleep(POLL_S)
    finally:
        progress.close()
    print(f"mapf up: stopping ({reason})", flush=True)
    return None


def log_probe(monitor: Monitor, probe: ZeroShotProbe, start: float) -> None:
    """One zero-shot record of the newest θ⁻ in metrics.jsonl and TensorBoard, and a line."""
    env_steps = int(monitor.total(ENV_WORKER, "env_steps"))
    record = probe.record(
        monitor.networks(), monitor.cfg, episode=monitor.episodes, env_steps=env_steps,
        wall_s=time.monotonic() - start, target_version=monitor.target_version,
    )
    monitor.run_dir.log(record, env_steps)
    print(probe.describe(record), flush=True)


def stop_reason(
    plan: Plan, monitor: Monitor, stopper: Stopper, deadline: float | None, envs: list[Child]
) -> str | None:
    if stopper.reason is not None:
        return stopper.reason
    if monitor.stop_asked is not None:
        return f"ctl/stop: {monitor.stop_asked}"
    if deadline is not None and time.monotonic() >= deadline:
        return "time budget reached"
    if monitor.episodes >= plan.cfg.episodes:
        return f"{monitor.episodes} episodes"
    if all(c.popen.poll() is not None for c in envs):
        return "every env worker finished its episodes"
    return None
