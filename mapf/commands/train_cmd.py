"""`mapf train --local`: train a team in this process with live progress, then evaluate it."""

from __future__ import annotations

import argparse
import difflib
import json
import signal
import time
from pathlib import Path
from types import FrameType
from typing import Any

import torch
from pydantic import ValidationError

from mapf.commands import zero_shot
from mapf.commands.argtypes import non_negative_int, positive_float, positive_int
from mapf.commands.final_eval import final_evaluation
from mapf.commands.progress import Progress
from mapf.commands.targets import TARGET, RunAverage, run_fraction, write_network
from mapf.commands.zero_shot import ProbeClock, ZeroShotProbe
from mapf.learn.evaluate import Network
from mapf.learn.presets import METHODS, TrainConfig, get_preset
from mapf.learn.runner import LocalRunner
from mapf.rundir import RunDir, load_settings


def add_parser(sub: Any) -> None:
    p = sub.add_parser("train", help="train a team (in-process with --local)")
    p.add_argument("--local", action="store_true", help="in-process runner (no zenoh)")
    p.add_argument("--preset", default="small", help="tiny | small | paper (default small)")
    p.add_argument("--minutes", type=positive_float, default=None,
                   help="wall-clock training budget")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default runs/<preset>-<time>)")
    p.add_argument("--device", default="cpu", help="cpu | cuda")
    p.add_argument("--resume", type=Path, default=None,
                   help="continue the run in this directory (give --minutes: without it the "
                        "run goes on to the preset's episode count)")
    p.add_argument("--method", choices=METHODS, default=None,
                   help="what learns: mapf-dqn (the paper's, default), or a baseline on the "
                        "same world and budget: independent | centralised | maddpg")
    p.add_argument("--seed", type=non_negative_int, default=None)
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="override the preset's episode count")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override any preset field, e.g. --set lr=1e-3 --set hidden=[256,256]",
    )
    p.add_argument("--teams", type=positive_int, default=None,
                   help="teams sharing the world (1-5; default the preset's), each with its own "
                        "slots, replay and θ⁻ (the same as --set teams=N)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="torch threads (default: torch's; use 1 when sharing the cores)")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    zero_shot.add_argument(p)
    p.set_defaults(func=run)


def apply_overrides(cfg: TrainConfig, pairs: list[str], **direct: Any) -> TrainConfig:
    """Validated overrides: every KEY must be a field and VALUE must parse (JSON, else string);
    a bad one is a ValueError naming the field and what it takes."""
    updates: dict[str, Any] = {k: v for k, v in direct.items() if v is not None}
    fields = TrainConfig.model_fields
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep:
            raise ValueError(f"--set {pair!r}: expected KEY=VALUE")
        if key not in fields:
            near = difflib.get_close_matches(key, fields, n=1)
            hint = f" (did you mean {near[0]}?)" if near else ""
            raise ValueError(f"--set {pair!r}: no preset field {key!r}{hint}; the fields: "
                             + ", ".join(sorted(fields)))
        try:
            updates[key] = json.loads(raw)
        except json.JSONDecodeError:
            updates[key] = raw
    try:
        return TrainConfig.model_validate({**cfg.model_dump(), **updates})
    except ValidationError as e:
        # A field's error names the field and the value; a check across fields has no field.
        problems = "; ".join(
            f"{'.'.join(str(x) for x in err['loc'])}={err.get('input')!r}: {err['msg']}"
            if err["loc"] else err["msg"] for err in e.errors())
        raise ValueError(f"bad setting: {problems}") from None


def check_device(device: str) -> None:
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ValueError(f"--device {device!r}: choose cpu or cuda")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device}: CUDA is not available on this machine")


def run(args: argparse.Namespace) -> int:
    if not args.local:
        raise ValueError("distributed training runs with `mapf up`; use `mapf train --local` here")
    check_device(args.device)
    if args.threads is not None:
        if args.threads < 1:
            raise ValueError(f"--threads must be at least 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    # Adam's second moments of weights that rarely see a gradient (input cells that are
    # almost always empty) decay into denormal floats, which the CPU handles ~8x slower:
    # measured 5.8 ms vs 0.74 ms per fused Adam step of the small team. Flush them to zero.
    torch.set_flush_denormal(True)
    if args.resume:
        cfg = load_settings(args.resume)
        out = Path(args.resume)
    else:
        base = get_preset(args.preset)
        cfg = apply_overrides(base, args.set, seed=args.seed, episodes=args.episodes,
                              method=args.method, teams=args.teams)
        out = args.out or Path("runs") / f"{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    runner = LocalRunner(cfg, device=args.device)
    if args.resume:
        runner.load_checkpoint(out / "checkpoint")
        print(f"resumed {out} at episode {runner.episode}, env step {runner.env_steps}")
    run_dir = RunDir(out, cfg, extra={"device": args.device, "runner": "local"})
    average = RunAverage(cfg, run_dir.path, runner.spec, resume=bool(args.resume))
    train_loop(runner, run_dir, args.minutes, args.zero_shot_every, average)
    if not args.no_eval:
        network: Network | list[Network] = runner.networks()
        if cfg.teams > 1:
            print(f"evaluating each of the {cfg.teams} teams' own θ⁻", flush=True)
        elif isinstance(network := runner.network(), torch.Tensor):
            print(f"evaluating {average.describe()}", flush=True)
            network = average.network(network)
        else:
            print("evaluating the slots, round-robin (no one network to evaluate)", flush=True)
        summary = final_evaluation(run_dir.path, network, cfg)
        print(json.dumps(summary))
    run_dir.close()
    return 0


def train_loop(
    runner: LocalRunner, run_dir: RunDir, minutes: float | None, zero_shot_every: float = 0.0,
    average: RunAverage | None = None,
) -> None:
    """Episodes until the budget ends or Ctrl-C; checkpoints on schedule and at the end; the
    zero-shot probe every `zero_shot_every` minutes (its time counts in the budget); each new
    θ⁻ round offered to the tail average θ̄."""
    cfg = runner.cfg
    average = average or RunAverage(cfg, run_dir.path, runner.spec, resume=False)
    stop = {"now": False}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop["now"] = True

    old = signal.signal(signal.SIGINT, on_signal), signal.signal(signal.SIGTERM, on_signal)
    deadline = time.monotonic() + minutes * 60 if minutes else None
    start, steps0, updates0 = time.monotonic(), runner.env_steps, runner.updates
    progress = Progress(total=cfg.episodes, start=runner.episode)
    probe, clock = ZeroShotProbe(), ProbeClock(zero_shot_every, start)
    try:
        while runner.episode < cfg.episodes and not stop["now"]:
            if deadline is not None and time.monotonic() >= deadline:
                break
            metrics = runner.run_episode()
            elapsed = max(time.monotonic() - start, 1e-9)
            metrics["env_steps_per_s"] = (runner.env_steps - steps0) / elapsed
            metrics["updates_per_s"] = (runner.updates - updates0) / elapsed
            metrics["wall_s"] = elapsed
            run_dir.log(metrics, runner.env_steps)
            progress.update(metrics)
            fraction = run_fraction(elapsed, minutes, runner.episode, cfg.episodes)
            average.offer(runner.target_flat(), runner.team.target_version, fraction)
            if runner.episode % cfg.checkpoint_every == 0:
                save(runner, run_dir, average)
            if clock.due(time.monotonic()):
                log_probe(runner, run_dir, probe, start)
    finally:
        progress.close()
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
    # A last averaging round so evaluation uses the slots as they ended.
    runner.team.average_target(runner.team.target_version + 1)
    fraction = run_fraction(time.monotonic() - start, minutes, runner.episode, cfg.episodes)
    average.offer(runner.target_flat(), runner.team.target_version, fraction)
    save(runner, run_dir, average)
    print(f"stopped at episode {runner.episode}, {runner.env_steps} env steps; "
          f"run in {run_dir.path}")


def log_probe(runner: LocalRunner, run_dir: RunDir, probe: ZeroShotProbe, start: float) -> None:
    """One zero-shot record (θ⁻ as it is now) in metrics.jsonl and TensorBoard, and a line."""
    record = probe.record(
        runner.networks(), runner.cfg, episode=runner.episode, env_steps=runner.env_steps,
        wall_s=time.monotonic() - start, target_version=runner.team.target_version,
    )
    # θ⁻ as probed, so any point of the curve can be evaluated later (`--target`).
    record["snapshot"] = f"snapshots/target-{record['wall_s'] / 60:05.1f}min.pt"
    save_target(run_dir.path, runner, record["snapshot"])
    run_dir.log(record, runner.env_steps)
    print(probe.describe(record), flush=True)


def save(runner: LocalRunner, run_dir: RunDir, average: RunAverage) -> None:
    runner.save_checkpoint(run_dir.checkpoint_dir)
    save_target(run_dir.path, runner)
    average.save(runner.env_steps)


def save_target(path: Path, runner: LocalRunner, name: str = TARGET) -> None:
    """θ⁻ with its network shape: everything `mapf eval` needs (atomically, as `name`)."""
    # With several teams, team 0's θ⁻ leads (as `flat`) and every team's follows.
    teams = ({"team_flats": [unit.team.target_flat() for unit in runner.units]}
             if runner.cfg.teams > 1 else {})
    write_network(path / name, runner.target_flat(), runner.spec,
                  version=runner.team.target_version, k=runner.cfg.k, env_steps=runner.env_steps,
                  **teams)
