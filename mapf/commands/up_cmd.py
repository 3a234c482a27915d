"""`mapf up`: the embedded distributed run — a router and every service as local processes."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from mapf.commands.final_eval import final_evaluation
from mapf.commands.launcher import STOP_WAIT_S, Child, Launcher, ServiceSpec
from mapf.commands.monitor import Monitor
from mapf.commands.progress import Progress
from mapf.commands.train_cmd import apply_overrides, check_device
from mapf.learn.presets import TrainConfig, get_preset
from mapf.rundir import RunDir
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, TARGET_AVERAGER, Keys, sanitize_id
from mapf.wire.session import SERVICE_RUNTIME, Router, SessionError, open_session
from mapf.wire.settings import DEFAULT_ROUTER, ZenohSettings

TEAM = "0"
START_TIMEOUT_S = 120.0  # torch imports on a loaded 2-core machine take a while
POLL_S = 0.2
PEER_LISTEN = "tcp/127.0.0.1:0"  # each peer service's own endpoint: any free loopback port
_ENDPOINT = re.compile(r"^(?P<proto>[a-z][a-z0-9+-]*)/(?P<host>.+):(?P<port>\d+)$")


class PortTaken(ValueError):
    """The router's port is in use: `mapf` reports it and exits 2."""


def add_parser(sub: Any) -> None:
    p = sub.add_parser("up", help="distributed training on this machine: router + services")
    p.add_argument("--preset", default="small", help="tiny | small | paper (default small)")
    p.add_argument("--agent-workers", type=int, default=2, help="agent worker processes")
    p.add_argument("--agent-threads", type=int, default=1,
                   help="torch threads per agent worker (default 1: processes share the cores)")
    p.add_argument("--env-workers", type=int, default=1, help="env worker processes")
    p.add_argument("--pin", action=argparse.BooleanOptionalAction, default=True,
                   help="give each agent worker its own core(s) when there are enough "
                        "(default on)")
    p.add_argument("--minutes", type=float, default=None, help="wall-clock training budget")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default runs/<preset>-up-<time>)")
    p.add_argument("--listen", default=DEFAULT_ROUTER,
                   help=f"the router's endpoint (default {DEFAULT_ROUTER})")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                   help="how the services join: peer (default: they also talk to each other "
                        "directly on loopback; the router keeps discovery and outside "
                        "watchers) or client (every message through the router)")
    p.add_argument("--run", default=None, help="run id in the keys (default: from --out)")
    p.add_argument("--device", default="cpu", help="agent workers' device: cpu | cuda")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--episodes", type=int, default=None, help="override the preset's episode count")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any preset field, e.g. --set lr=1e-3")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class Plan:
    """Everything decided before any process starts."""

    cfg: TrainConfig
    out: Path
    keys: Keys
    listen: str
    connect: str
    device: str
    services: list[ServiceSpec]


def connect_endpoint(listen: str) -> str:
    """Where local clients reach a router listening on `listen` (a wildcard host → loopback)."""
    m = _ENDPOINT.match(listen)
    if m is None:
        raise ValueError(f"--listen {listen!r}: expected an endpoint like tcp/127.0.0.1:7447")
    if int(m["port"]) == 0:
        raise ValueError("--listen: give a port (0 would leave the services no way to find it)")
    host = "127.0.0.1" if m["host"] in ("0.0.0.0", "[::]", "::") else m["host"]
    return f"{m['proto']}/{host}:{m['port']}"


def split_slots(total: int, workers: int) -> list[int]:
    """The team's slots over the agent workers, as evenly as possible."""
    if workers < 1:
        raise ValueError(f"--agent-workers must be at least 1, got {workers}")
    if workers > total:
        raise ValueError(f"--agent-workers {workers}: the preset has only {total} slots")
    return [total // workers + (i < total % workers) for i in range(workers)]


def agent_cpus(workers: int, threads: int, pin: bool) -> list[str | None]:
    """Each agent worker's MAPF_CPUS: its own `threads` cores, or None for all if too few."""
    cpus = sorted(os.sched_getaffinity(0))
    if not pin or workers * threads > len(cpus):
        return [None] * workers
    return [",".join(map(str, cpus[i * threads:(i + 1) * threads])) for i in range(workers)]


def zenoh_mode_env(mode: str) -> dict[str, str]:
    """The services' MAPF_ZENOH__* for `--zenoh-mode`.

    Peers on one host (DESIGN §1) still connect to the router, which gossips their loopback
    endpoints, and then send to each other directly: one hop per message instead of two. On
    2 cores that took the router's 0.65 ms of CPU per env step to 0.09 and gave ~9 % more
    env-steps/s (README "Assumptions"). Clients and `zenoh` CLI sessions on the router still
    see every message, since the router subscribes for them.
    """
    if mode == "client":
        return {"MAPF_ZENOH__MODE": "client"}
    if mode == "peer":
        return {"MAPF_ZENOH__MODE": "peer", "MAPF_ZENOH__LISTEN": json.dumps([PEER_LISTEN])}
    raise ValueError(f"--zenoh-mode {mode!r}: choose peer or client")


def service_runtime_env() -> dict[str, str]:
    """ZENOH_RUNTIME for the services `mapf up` starts, unless the user set one.

    Only for `mapf up`: its links are loopback, so a dead peer always closes its socket, and
    the one thread never waits out a cut link's close (see ROUTER_RUNTIME).
    """
    return {} if "ZENOH_RUNTIME" in os.environ else {"ZENOH_RUNTIME": SERVICE_RUNTIME}


def make_plan(args: argparse.Namespace) -> Plan:
    check_device(args.device)
    if args.agent_threads < 1:
        raise ValueError(f"--agent-threads must be at least 1, got {args.agent_threads}")
    if args.env_workers < 1:
        raise ValueError(f"--env-workers must be at least 1, got {args.env_workers}")
    if args.minutes is not None and args.minutes <= 0:
        raise ValueError(f"--minutes must be positive, got {args.minutes}")
    base = get_preset(args.preset)
    cfg = apply_overrides(base, args.set, seed=args.seed, episodes=args.episodes)
    out = args.out or Path("runs") / f"{cfg.name}-up-{time.strftime('%Y%m%d-%H%M%S')}"
    keys = Keys(args.run or sanitize_id(Path(out).resolve().name))
    connect = connect_endpoint(args.listen)
    # Only what differs from the named preset travels, as MAPF_PRESET_OVERRIDES.
    full, named = cfg.model_dump(mode="json"), base.model_dump(mode="json")
    overrides = {k: v for k, v in full.items() if named[k] != v}
    common = {
        "MAPF_RUN": keys.run, "MAPF_TEAM": TEAM, "MAPF_PRESET": base.name,
        "MAPF_PRESET_OVERRIDES": json.dumps(overrides), "MAPF_ZENOH__CONNECT": connect,
        "MAPF_METRICS_INTERVAL_S": "1.0",
        "OMP_NUM_THREADS": "1",  # one torch thread per process (services' default) and BLAS
        **zenoh_mode_env(args.zenoh_mode),
        **service_runtime_env(),
    }

    def spec(service: str, sid: str, **extra: str) -> ServiceSpec:
        env = {**common, "MAPF_SERVICE_ID": sid}
        env.update({f"MAPF_{k.upper()}": v for k, v in extra.items()})
        return ServiceSpec(service, sid, env)

    replay_dir = Path(out).resolve() / "checkpoint" / "replay"
    services = [
        spec(REPLAY, "replay", checkpoint_dir=str(replay_dir)),
        spec(TARGET_AVERAGER, "target_averager"),
    ]
    pins = agent_cpus(args.agent_workers, args.agent_threads, args.pin)
    for i, n in enumerate(split_slots(cfg.slots, args.agent_workers)):
        pin = {} if pins[i] is None else {"cpus": str(pins[i])}
        services.append(spec(AGENT_WORKER, f"agent_worker-{i}", slots=str(n), device=args.device,
                             torch_threads=str(args.agent_threads), **pin))
    per_env = math.ceil(cfg.episodes / args.env_workers)  # the supervisor also stops at the total
    for i in range(args.env_workers):
        services.append(spec(ENV_WORKER, f"env_worker-{i}", env_id=f"env-{i}",
                             max_episodes=str(per_env)))
    return Plan(cfg, Path(out), keys, args.listen, connect, args.device, services)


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


def describe_exit(child: Child) -> str:
    rc = child.popen.returncode
    how = f"was killed by {signal.Signals(-rc).name}" if rc < 0 else f"exited with code {rc}"
    tail = "\n".join(f"    {line}" for line in child.tail(15).splitlines())
    return f"{child.name} {how} (log {child.log}); last lines:\n{tail}"


def run(args: argparse.Namespace) -> int:
    plan = make_plan(args)
    stopper = Stopper()
    try:
        return up(plan, args.no_eval, args.minutes, stopper)
    finally:
        stopper.restore()


def up(plan: Plan, no_eval: bool, minutes: float | None, stopper: Stopper) -> int:
    """Start, supervise, stop (always, in reverse order of starting), then evaluate."""
    with ExitStack() as stack:
        router = open_router(plan.listen)  # first: a taken port fails before anything starts
        stack.callback(router.close)
        run_dir = RunDir(plan.out, plan.cfg, extra={
            "runner": "up", "device": plan.device, "run": plan.keys.run, "listen": plan.listen,
            "team": TEAM, "services": {s.id: s.service for s in plan.services},
        })
        stack.callback(run_dir.close)
        session = open_session(ZenohSettings(mode="client", connect=[plan.connect]), timeout_s=10)
        stack.callback(session.close)
        monitor = Monitor(session, plan.keys, TEAM, run_dir, plan.cfg)
        stack.callback(monitor.close)
        launcher = Launcher(run_dir.path / "logs")
        stack.callback(shut_down, launcher, monitor)  # runs first, also on a crash
        failure = supervise(plan, launcher, monitor, stopper, minutes)
    if failure is not None:
        print(f"mapf up: {failure}", file=sys.stderr)
        return 1
    target = monitor.ensure_target()
    print(f"stopped at episode {monitor.episodes}, {int(monitor.total(ENV_WORKER, 'env_steps'))} "
          f"env steps, θ⁻ version {monitor.target_version}; run in {run_dir.path}", flush=True)
    if no_eval or monitor.episodes == 0:
        return 0
    stopper.restore()  # a second Ctrl-C may interrupt the evaluation
    try:
        print(json.dumps(final_evaluation(run_dir.path, target, plan.cfg)))
    except KeyboardInterrupt:
        print("mapf up: final evaluation interrupted", file=sys.stderr)
        return 130
    return 0


def supervise(
    plan: Plan, launcher: Launcher, monitor: Monitor, stopper: Stopper, minutes: float | None
) -> str | None:
    """Start every service, wait for them, train; a failure message if a child died."""
    for s in plan.services:
        launcher.start(s)
    print(f"mapf up: router on {plan.listen}, run {plan.keys.run!r}, "
          f"{len(plan.services)} services (logs in {launcher.log_dir})", flush=True)
    failure = wait_until_up(launcher, monitor, stopper)
    if failure is not None or stopper.reason is not None:
        return failure
    monitor.fetch_target()  # θ⁻ version 0 at once: target.pt exists from the start
    failure = train(plan, launcher, monitor, stopper, minutes)
    if failure is None:
        monitor.fetch_target()  # the newest θ⁻, before the averager goes
    return failure


def shut_down(launcher: Launcher, monitor: Monitor) -> None:
    """Stop every child, then take their final metrics and record every service's counters."""
    t0 = time.monotonic()
    codes = launcher.stop_all()
    if launcher.killed:
        print(f"mapf up: {', '.join(launcher.killed)} did not exit within "
              f"{STOP_WAIT_S:.0f}s of SIGTERM; killed", file=sys.stderr)
    print(f"mapf up: {len(codes)} services stopped in {time.monotonic() - t0:.1f}s", flush=True)
    time.sleep(0.3)  # the services' last metrics, published as they closed, are in flight
    monitor.poll()
    monitor.write_counters(launcher.log_dir / "counters.json", exit_codes=codes)


def wait_until_up(launcher: Launcher, monitor: Monitor, stopper: Stopper) -> str | None:
    """Wait for every service's liveliness token; a failure message if one died or none came."""
    want = {c.name for c in launcher.children}
    deadline = time.monotonic() + START_TIMEOUT_S
    t0 = time.monotonic()
    while stopper.reason is None:
        dead = launcher.exited()
        if dead:
            return describe_exit(dead[0])
        missing = want - monitor.alive_ids()
        if not missing:
            print(f"mapf up: all services up in {time.monotonic() - t0:.1f}s", flush=True)
            return None
        if time.monotonic() >= deadline:
            return f"{', '.join(sorted(missing))} not up after {START_TIMEOUT_S:.0f}s (see logs)"
        time.sleep(POLL_S)
    return None


def train(
    plan: Plan, launcher: Launcher, monitor: Monitor, stopper: Stopper, minutes: float | None
) -> str | None:
    """Progress until the budget, the episodes, a signal or ctl/stop; a message on a crash."""
    monitor.start_clock()
    deadline = time.monotonic() + minutes * 60 if minutes else None
    progress = Progress(total=plan.cfg.episodes)
    envs = [c for c in launcher.children if c.spec.service == ENV_WORKER]
    reason: str | None = None
    try:
        while reason is None:
            for rec in monitor.poll():
                progress.update(rec)
            for c in launcher.exited():
                if not (c in envs and c.popen.returncode == 0):  # an env done with its episodes
                    return describe_exit(c)
            reason = stop_reason(plan, monitor, stopper, deadline, envs)
            if reason is None:
                time.sleep(POLL_S)
    finally:
        progress.close()
    print(f"mapf up: stopping ({reason})", flush=True)
    return None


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
