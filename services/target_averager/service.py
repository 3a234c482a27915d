"""target_averager: closes θ⁻ rounds from workers' partial sums; broadcasts and serves θ⁻."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from mapf.learn.averaging import slot_weighted_mean
from mapf.learn.ensemble import init_flat
from mapf.learn.runner import net_spec
from mapf.service_state import FORMAT, load_torch, save_torch_atomic, spec_dict, target_state_path
from mapf.wire.arrays import crc32
from mapf.wire.codec import encode
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.messages import TargetMsg, WeightsMsg, WireSpec
from services.common import Shell
from services.target_averager.settings import AveragerSettings


@dataclass
class Round:
    number: int
    opened: float  # monotonic time of its first weights
    expected: set[str]  # agent workers alive then: a worker joining later is not waited for
    sums: dict[str, tuple[np.ndarray, int]] = field(default_factory=dict)


class TargetAverager:
    """Rounds r = env_step // τ; θ⁻ version r = slot-weighted mean of the sums received for r."""

    def __init__(self, s: AveragerSettings, shell: Shell) -> None:
        self.s, self.shell = s, shell
        cfg = s.train_config()
        spec = net_spec(cfg)
        self.spec = WireSpec.of(spec)
        self.team = s.team
        self.key = shell.keys.target(s.team)
        self.rounds: dict[int, Round] = {}
        self.last_missing: set[str] = set()  # live workers the last round closed without
        # Its own team's workers only: another team's never send here, and waiting for them
        # closed every round by its deadline.
        self.members = LivelinessWatcher(shell.session, shell.keys.team_members(s.team))
        shell.on_close(self.members)
        # Version 0 is the common initial network every worker starts from (DESIGN §4).
        self.target = self._target_msg(0, init_flat(spec, cfg.seed).numpy(), [], 1)
        self.target_payload = encode(self.target)
        self.state_path = None if s.state_dir is None else target_state_path(s.state_dir, s.team)
        self.restore()
        self.weights = shell.subscribe("weights", shell.keys.team_weights(s.team), s.weights_queue)
        self.queries = shell.queryable("target", self.key)
        shell.counters.zero(
            "weights_received", "rounds_closed", "rounds_by_deadline", "rounds_superseded",
            "stale_weights", "duplicate_weights",
        )
        shell.add_gauges(lambda: {
            "version": self.target.version, "contributors": len(self.target.contributors),
            "target_slots": self.target.slot_count, "live_workers": len(self.live()),
            "pending_rounds": len(self.rounds),
        })

    def live(self) -> set[str]:
        return {k.rsplit("/", 1)[-1] for k in self.members.members()}

    def run(self) -> int:
        self.shell.ready()
        while not self.shell.stopping:
            self.shell.wait(0.1)  # liveliness and deadlines are polled: wake at least this often
            self.shell.poll_ctl()
            for r in self.weights.drain():
                msg = self.shell.decode(WeightsMsg, r)
                if msg is not None:
                    self.add(r.key, msg)
            self.close_ready_rounds()
            while (q := self.queries.get(timeout=0)) is not None:
                try:
                    q.reply(self.key, self.target_payload)
                finally:
                    q.drop()
        return 0

    def add(self, key: str, msg: WeightsMsg) -> None:
        parsed = self.shell.keys.parse(key)
        worker = parsed.worker if parsed is not None else None
        if worker is None or msg.team != self.team:
            return self.shell.reject(key, "wrong_team", f"team {msg.team!r}")
        if msg.spec != self.spec:
            return self.shell.reject(key, "wrong_spec", f"spec {msg.spec!r}")
        if msg.round <= self.target.version:
            self.shell.counters.inc("stale_weights")
            return None
        rnd = self.rounds.get(msg.round)
        if rnd is None:
            rnd = self.rounds[msg.round] = Round(msg.round, time.monotonic(), self.live())
        if worker in rnd.sums:
            self.shell.counters.inc("duplicate_weights")
        rnd.sums[worker] = (msg.theta_sum, msg.slot_count)
        self.shell.counters.inc("weights_received")
        return None

    def close_ready_rounds(self) -> None:
        """Close the newest ready round; older open rounds are superseded by it."""
        now, live = time.monotonic(), self.live()
        ready = [
            r for r in self.rounds.values()
            if not ((r.expected & live) - set(r.sums))
            or now - r.opened >= self.s.round_deadline_s
        ]
        if not ready:
            return
        newest = max(ready, key=lambda r: r.number)
        for n in [n for n in self.rounds if n <= newest.number]:
            rnd = self.rounds.pop(n)
            if rnd is not newest:
                self.shell.counters.inc("rounds_superseded")
        missing = (newest.expected & live) - set(newest.sums)
        if missing:
            self.shell.counters.inc("rounds_by_deadline")
        if missing != self.last_missing:  # once per change: a frozen worker would log every round
            if missing:
                self.shell.log.warning("θ⁻ v%d closed by its deadline: no weights from %s",
                                       newest.number, ", ".join(sorted(missing)))
            self.last_missing = missing
        self.broadcast(newest)

    def broadcast(self, rnd: Round) -> None:
        workers = sorted(rnd.sums)
        sums = [torch.from_numpy(np.array(rnd.sums[w][0])) for w in workers]
        counts = [rnd.sums[w][1] for w in workers]
        theta = slot_weighted_mean(sums, counts).numpy()
        self.target = self._target_msg(rnd.number, theta, workers, sum(counts))
        self.target_payload = encode(self.target)
        self.shell.pubs.put(self.key, self.target_payload, block=True)
        self.save_state()  # after the put: the workers need not wait for the disk
        self.shell.counters.inc("rounds_closed")
        self.shell.log.info(
            "θ⁻ v%d from %s (%d slots)", rnd.number, ", ".join(workers), sum(counts)
        )

    # ---- resume state ------------------------------------------------------------------------
    def restore(self) -> None:
        """θ⁻ from the state file: served at once, and rounds go on after its version."""
        if self.state_path is None or not self.state_path.is_file():
            return
        data = load_torch(self.state_path)
        if data["spec"] != spec_dict(self.spec) or data["team"] != self.team:
            raise SystemExit(f"target_averager: {self.state_path}: saved for team "
                             f"{data['team']!r}, network {data['spec']}; this averager is team "
                             f"{self.team!r}, {spec_dict(self.spec)} (move the file away to "
                             "start from version 0)")
        theta = data["theta"].numpy()
        self.target = self._target_msg(int(data["version"]), theta, list(data["contributors"]),
                                       int(data["slot_count"]))
        self.target_payload = encode(self.target)
        self.shell.counters.set("restored_version", self.target.version)
        self.shell.log.info("restored θ⁻ v%d from %s", self.target.version, self.state_path)

    def save_state(self) -> None:
        """The current θ⁻ (one network: ~0.4 MB for small), atomically."""
        if self.state_path is None:
            return
        t = self.target
        save_torch_atomic(self.state_path, {
            "format": FORMAT, "team": self.team, "spec": spec_dict(self.spec),
            "version": t.version, "theta": torch.from_numpy(np.array(t.theta, dtype=np.float32)),
            "contributors": list(t.contributors), "slot_count": t.slot_count,
        })

    def _target_msg(
        self, version: int, theta: np.ndarray, workers: list[str], slots: int
    ) -> TargetMsg:
        theta = np.ascontiguousarray(theta, dtype=np.float32)
        return TargetMsg(
            **self.shell.stamp(self.key), team=self.team, version=version, theta=theta,
            spec=self.spec, checksum=crc32(theta), contributors=workers, slot_count=slots,
        )


def run(settings: AveragerSettings, shell: Shell) -> int:
    settings.apply_torch()
    return TargetAverager(settings, shell).run()
