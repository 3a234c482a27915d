"""What `mapf up` will start, decided before anything starts: services, their MAPF_* and cores."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from mapf.commands import up_resume
from mapf.commands.launcher import ServiceSpec
from mapf.commands.train_cmd import apply_overrides, check_device
from mapf.learn.presets import TrainConfig, get_preset
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, TARGET_AVERAGER, Keys, sanitize_id
from mapf.wire.session import SERVICE_RUNTIME
from mapf.wire.settings import DEFAULT_ROUTER

TEAM = "0"
PEER_LISTEN = "tcp/127.0.0.1:0"  # each peer service's own endpoint: any free loopback port
_ENDPOINT = re.compile(r"^(?P<proto>[a-z][a-z0-9+-]*)/(?P<host>.+):(?P<port>\d+)$")


@dataclass(frozen=True)
class Plan:
    """Everything decided before any process starts."""

    cfg: TrainConfig
    out: Path
    keys: Keys
    listen: str | None  # the embedded router's endpoint; None: joining one (`--connect`)
    connect: str
    device: str
    services: list[ServiceSpec]
    resume: bool = False  # continuing the run in `out` (`--resume`)


def connect_endpoint(listen: str, flag: str = "--listen") -> str:
    """Where local clients reach a router listening on `listen` (a wildcard host → loopback)."""
    m = _ENDPOINT.match(listen)
    if m is None:
        raise ValueError(f"{flag} {listen!r}: expected an endpoint like tcp/127.0.0.1:7447")
    if int(m["port"]) == 0:
        raise ValueError(f"{flag}: give a port (0 would leave the services no way to find it)")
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
    """The whole plan from `mapf up`'s arguments; a bad one raises ValueError naming it."""
    check_device(args.device)
    if args.agent_threads < 1:
        raise ValueError(f"--agent-threads must be at least 1, got {args.agent_threads}")
    if args.env_workers < 1:
        raise ValueError(f"--env-workers must be at least 1, got {args.env_workers}")
    if args.minutes is not None and args.minutes <= 0:
        raise ValueError(f"--minutes must be positive, got {args.minutes}")
    base, cfg, out, saved = run_config(args)
    keys = Keys((args.run or sanitize_id(out.resolve().name)) if saved is None else saved.run)
    listen, connect = router_endpoints(args.listen, args.connect)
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

    # Every service that keeps state keeps it in the run directory: `--resume` continues it.
    state = str(up_resume.state_dir(out))
    services: list[ServiceSpec] = []
    pins = agent_cpus(args.agent_workers * cfg.teams, args.agent_threads, args.pin)
    for t in range(cfg.teams):  # each team its own replay, averager and agent workers
        team, suffix = str(t), f"-team{t}" if t else ""  # team 0 keeps the one-team names
        services += [
            spec(REPLAY, f"replay{suffix}", team=team,
                 checkpoint_dir=str(up_resume.replay_dir(out, t))),
            spec(TARGET_AVERAGER, f"target_averager{suffix}", team=team, state_dir=state),
        ]
        for i, n in enumerate(split_slots(cfg.slots, args.agent_workers)):
            pin = pins[t * args.agent_workers + i]
            services.append(spec(AGENT_WORKER, f"agent_worker{suffix}-{i}", team=team,
                                 slots=str(n), device=args.device,
                                 torch_threads=str(args.agent_threads), state_dir=state,
                                 **({} if pin is None else {"cpus": pin})))
    per_env = math.ceil(cfg.episodes / args.env_workers)  # the supervisor also stops at the total
    for i in range(args.env_workers):
        services.append(spec(ENV_WORKER, f"env_worker-{i}", env_id=f"env-{i}",
                             max_episodes=str(per_env), state_dir=state))
    if saved is None:
        up_resume.check_fresh(out)
    else:
        up_resume.check_same_services(out, saved.services, {s.id: s.service for s in services})
    return Plan(cfg, out, keys, listen, connect, args.device, services,
                resume=saved is not None)


def router_endpoints(listen: str | None, connect: str | None) -> tuple[str | None, str]:
    """(where our own router listens, or None to join one; where the services connect)."""
    if connect is None:
        listen = listen or DEFAULT_ROUTER
        return listen, connect_endpoint(listen)
    if listen is not None:
        raise ValueError(f"--connect {connect} joins a router, --listen {listen} starts one: "
                         "give one of them")
    return None, connect_endpoint(connect, "--connect")


def run_config(
    args: argparse.Namespace,
) -> tuple[TrainConfig, TrainConfig, Path, up_resume.SavedRun | None]:
    """(named preset, config, run directory, the saved run if `--resume`): a resumed run keeps
    its preset, overrides and run id; only --episodes (the run's total) may change."""
    if args.resume is None:
        base = get_preset(args.preset or "small")
        cfg = apply_overrides(base, args.set, seed=args.seed, episodes=args.episodes,
                              teams=args.teams)
        if cfg.method != "mapf-dqn" or cfg.ablated:
            raise ValueError(f"method {cfg.method!r} and the ablations train in process only: "
                             "use `mapf train --local --method …` (the services run mapf-dqn)")
        out = args.out or Path("runs") / f"{cfg.name}-up-{time.strftime('%Y%m%d-%H%M%S')}"
        return base, cfg, Path(out), None
    out = Path(args.resume)
    saved = up_resume.load_up_run(out)
    fixed = {"--set": args.set, "--seed": args.seed is not None,
             "--preset": args.preset not in (None, saved.cfg.name),
             "--out": args.out is not None and Path(args.out).resolve() != out.resolve(),
             "--run": args.run not in (None, saved.run),
             "--teams": args.teams not in (None, saved.cfg.teams)}
    clash = [name for name, given in fixed.items() if given]
    if clash:
        raise ValueError(f"--resume {out}: {', '.join(clash)} would change the run; it goes on "
                         "with its own settings (only --episodes, its total, may change)")
    cfg = apply_overrides(saved.cfg, [], episodes=args.episodes)
    return get_preset(cfg.name), cfg, out, saved
