"""`mapf up`'s view of the run: metrics and θ⁻ from zenoh into the run directory."""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
import zenoh

from mapf.commands.targets import TARGET, RunAverage, write_network
from mapf.learn.ensemble import init_flat
from mapf.learn.evaluate import Network
from mapf.learn.presets import TrainConfig
from mapf.learn.runner import net_spec
from mapf.rundir import RunDir, write_json_atomic
from mapf.wire.codec import Rejections
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, Keys
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.messages import CtlMsg, MetricsMsg, TargetMsg, WireSpec
from mapf.wire.pubsub import BoundedSubscriber, query, undeclare_all
from mapf.wire.seq import SeqTracker

log = logging.getLogger("mapf.up")


class Monitor:
    """Subscribes to metrics, θ⁻ and ctl/stop; writes metrics.jsonl/TensorBoard and target.pt.

    Every episode result an env worker publishes becomes one metrics.jsonl line, numbered
    run-wide and completed with the other services' latest counters (updates, loss, replay
    size), so the file reads like `train --local`'s.
    """

    def __init__(
        self, session: zenoh.Session, keys: Keys, team: str, run_dir: RunDir, cfg: TrainConfig
    ) -> None:
        self.session, self.keys, self.team = session, keys, team
        self.run_dir, self.cfg = run_dir, cfg
        self.spec = WireSpec.of(net_spec(cfg))
        self.rejections = Rejections(log)
        self.seqs = SeqTracker()  # gaps in metrics seq = episode lines we never saw
        # Large queue: a burst of episode results while we write TensorBoard must not drop.
        self.metrics = BoundedSubscriber(session, keys.all_metrics(), maxsize=65_536)
        # One team: the run's. Several: teams "0" … "N-1" (as the env worker names them),
        # each with its own θ⁻; team 0's leads (target_version, target.pt's `flat`).
        self.team_ids = [team] if cfg.teams == 1 else [str(t) for t in range(cfg.teams)]
        self.targets = [BoundedSubscriber(session, keys.target(t), maxsize=8)
                        for t in self.team_ids]
        self.ctl = BoundedSubscriber(session, keys.ctl("stop"), maxsize=16)
        self.alive = LivelinessWatcher(session, keys.all_alive())
        self.latest: dict[tuple[str, str], dict[str, int | float]] = {}
        # A restarted service counts from 0 again (a new epoch): its earlier processes' last
        # counters are kept, so counters.json still shows what they lost.
        self.epochs: dict[tuple[str, str], int] = {}
        self.earlier: dict[tuple[str, str], list[dict[str, int | float]]] = {}
        self.alive_since: dict[str, float] = {}  # service id → when its token last appeared
        self.episodes = 0
        self.env_steps0 = self.updates0 = 0  # where a resumed run stood: rates count from here
        self.versions: dict[str, int] = {}  # each team's newest θ⁻ version …
        self.flats: dict[str, torch.Tensor] = {}  # … and that θ⁻
        self.stop_asked: str | None = None  # reason of a ctl/stop seen on the run
        self.start: float | None = None

    # ---- what is up ------------------------------------------------------------------------
    def alive_ids(self) -> set[str]:
        """Service ids with a liveliness token now; the first env worker's starts the clock."""
        for key, up in self.alive.poll():
            if up:
                self.alive_since[key.rsplit("/", 1)[-1]] = time.monotonic()
        members = self.alive.members()
        if self.start is None and any(f"/{ENV_WORKER}/" in k for k in members):
            self.start_clock()
        return {k.rsplit("/", 1)[-1] for k in members}

    def start_clock(self) -> None:
        """Rates (env-steps/s, updates/s) and wall_s count from here: episodes have begun.

        An env worker starts episodes as soon as some agent worker is up, possibly before
        every service is, so the clock starts with it, not when all are up.
        """
        if self.start is None:
            self.start = time.monotonic()

    def resume_from(self, episodes: int, env_steps: int, updates: int) -> None:
        """Go on numbering episodes after `episodes`; rates count what this run adds to the
        services' run totals (a restored env or agent worker counts on from its state)."""
        self.episodes, self.env_steps0, self.updates0 = episodes, env_steps, updates

    # ---- polling ---------------------------------------------------------------------------
    def poll(self) -> list[dict[str, Any]]:
        """Take everything received; returns the episode records written since the last poll."""
        records = []
        for r in self.metrics.drain():
            msg = self.rejections.decode(MetricsMsg, r.key, r.payload)
            if msg is None:
                continue
            self.seqs.observe(msg.producer, msg.epoch, msg.seq, r.key)
            who = (msg.service, msg.id)
            if self.epochs.setdefault(who, msg.epoch) != msg.epoch:
                self.epochs[who] = msg.epoch
                if who in self.latest:
                    self.earlier.setdefault(who, []).append(self.latest[who])
            self.latest[who] = dict(msg.counters)
            if msg.service == ENV_WORKER and msg.episode_result is not None:
                records.append(self._record(dict(msg.episode_result)))
        for sub in self.targets:
            newest: TargetMsg | None = None
            for r in sub.drain():
                t = self.rejections.decode(TargetMsg, r.key, r.payload)
                if t is not None and (newest is None or t.version > newest.version):
                    newest = t
            if newest is not None:
                self.take_target(newest)
        for r in self.ctl.drain():
            c = self.rejections.decode(CtlMsg, r.key, r.payload)
            if c is not None:
                self.stop_asked = c.reason or "ctl/stop"
        return records

    def total(self, service: str, name: str) -> float:
        return sum(float(c.get(name, 0)) for (s, _), c in self.latest.items() if s == service)

    def _mean(self, service: str, name: str) -> float | None:
        vals = [float(c[name]) for (s, _), c in self.latest.items() if s == service and name in c]
        return float(np.mean(vals)) if vals else None

    def _record(self, result: dict[str, Any]) -> dict[str, Any]:
        result = fold_team_results(result, len(self.team_ids))
        self.episodes += 1
        self.start_clock()
        assert self.start is not None
        elapsed = max(time.monotonic() - self.start, 1e-9)
        env_steps = int(self.total(ENV_WORKER, "env_steps"))
        updates = int(self.total(AGENT_WORKER, "updates"))
        rec = {
            **result,
            "env_episode": result.get("episode"),  # the env worker's own count (drives its ε)
            "episode": self.episodes,
            "success": float(bool(result.get("success"))),
            "env_steps": env_steps,
            "updates": updates,
            "loss": self._mean(AGENT_WORKER, "loss"),
            "q_mean": self._mean(AGENT_WORKER, "q_mean"),
            "replay_size": int(self.total(REPLAY, "size")),
            "target_version": max(self.target_version, 0),
            "env_steps_per_s": max(env_steps - self.env_steps0, 0) / elapsed,
            "updates_per_s": max(updates - self.updates0, 0) / elapsed,
            "wall_s": elapsed,
        }
        self.run_dir.log(rec, env_steps)
        return rec

    # ---- θ⁻ --------------------------------------------------------------------------------
    @property
    def target_version(self) -> int:
        """The lead team's newest θ⁻ version; -1 before any."""
        return self.versions.get(self.team_ids[0], -1)

    @property
    def target_flat(self) -> torch.Tensor | None:
        return self.flats.get(self.team_ids[0])

    def fetch_target(self, timeout_s: float = 2.0) -> None:
        """Ask each averager for its newest θ⁻ (a broadcast may have been lost or not seen)."""
        for team in self.team_ids:
            for r in query(self.session, self.keys.target(team), timeout_s=timeout_s):
                if r.kind == "reply":
                    t = self.rejections.decode(TargetMsg, r.key, r.payload)
                    if t is not None:
                        self.take_target(t)

    def take_target(self, t: TargetMsg) -> None:
        if t.team not in self.team_ids or t.spec != self.spec:
            log.warning("ignoring θ⁻ of team %r spec %r", t.team, t.spec)
            return
        if t.version <= self.versions.get(t.team, -1):
            return
        self.versions[t.team] = t.version
        self.flats[t.team] = torch.from_numpy(np.array(t.theta, dtype=np.float32))
        self.save_target()

    def ensure_target(self) -> torch.Tensor:
        """The lead team's θ⁻ for evaluation (`ensure_targets` gives every team's)."""
        return self.ensure_targets()[0]

    def ensure_targets(self) -> list[torch.Tensor]:
        """Each team's θ⁻; a team without any broadcast gets version 0 (the common initial
        network)."""
        missing = [t for t in self.team_ids if t not in self.flats]
        if missing:
            log.warning("no θ⁻ received from the averager of team(s) %s; they evaluate "
                        "version 0", ", ".join(missing))
            for t in missing:
                self.versions[t] = 0
                self.flats[t] = init_flat(net_spec(self.cfg), self.cfg.seed)
            self.save_target()
        return [self.flats[t] for t in self.team_ids]

    def networks(self) -> Network | list[Network]:
        """What evaluation drives bodies with: θ⁻, or each team's θ⁻ with several teams."""
        flats: list[Network] = list(self.ensure_targets())
        return flats[0] if len(flats) == 1 else flats

    def offer_target(self, average: RunAverage, fraction: float) -> None:
        """The newest θ⁻ into the run's θ̄, and average.pt rewritten when it was taken."""
        if average.offer(self.target_flat, self.target_version, fraction):
            average.save(int(self.total(ENV_WORKER, "env_steps")))

    def save_target(self) -> None:
        """target.pt in `train --local`'s format (what `mapf eval` loads), written atomically;
        with several teams once every team has one, team 0's as `flat` and all as
        `team_flats`."""
        if len(self.flats) < len(self.team_ids):
            return
        flats = [self.flats[t] for t in self.team_ids]
        teams = {"team_flats": flats} if len(flats) > 1 else {}
        write_network(self.run_dir.path / TARGET, flats[0], net_spec(self.cfg),
                      version=self.target_version, k=self.cfg.k,
                      env_steps=int(self.total(ENV_WORKER, "env_steps")), **teams)

    # ---- the end ---------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """What the monitor itself saw: lost metrics, rejected messages, queue drops."""
        return {
            "episodes_logged": self.episodes, "target_version": self.target_version,
            "metrics_queue_dropped": self.metrics.dropped, "rejected": self.rejections.as_dict(),
            **self.seqs.counters(),
        }

    def write_counters(
        self, path: Path, exit_codes: Mapping[str, int | None],
        restarts: Mapping[str, Any] | None = None,
    ) -> None:
        """Every service's last counters, the monitor's own and the exit codes, for debugging;
        with restarts, also those and the last counters of each earlier process of a service."""
        data: dict[str, Any] = {f"{s}/{i}": c for (s, i), c in sorted(self.latest.items())}
        data["mapf_up/monitor"] = self.summary()
        data["mapf_up/exit_codes"] = dict(exit_codes)
        if restarts is not None:
            data["mapf_up/restarts"] = dict(restarts)
            data["mapf_up/earlier_processes"] = {
                f"{s}/{i}": runs for (s, i), runs in sorted(self.earlier.items())}
        write_json_atomic(path, data)

    def close(self) -> None:
        undeclare_all(self.metrics, *self.targets, self.ctl, self.alive)


def fold_team_results(result: dict[str, Any], teams: int) -> dict[str, Any]:
    """An env worker's team<t>_completion / team<t>_reward_per_agent scalars as the lists
    `train --local` writes (team_completion, team_reward_per_agent)."""
    if teams == 1:
        return result
    out = dict(result)
    for name in ("completion", "reward_per_agent"):
        keys = [f"team{t}_{name}" for t in range(teams)]
        if all(k in out for k in keys):
            out[f"team_{name}"] = [out.pop(k) for k in keys]
    return out
