"""agent_worker: a shard of a team's slot networks acting for env bodies and learning."""

from __future__ import annotations

import time
import zlib

import numpy as np
import torch

from mapf.learn.runner import net_spec
from mapf.learn.team import SlotTeam
from mapf.learn.world_setup import spatial_shape
from mapf.service_state import agent_state_path
from mapf.wire.arrays import crc32
from mapf.wire.liveliness import declare_alive
from mapf.wire.messages import (
    ActMsg,
    ObsMsg,
    TargetMsg,
    TransitionsMsg,
    WeightsMsg,
    WireSpec,
)
from mapf.wire.pubsub import matching, query
from services.agent_worker import state as saved
from services.agent_worker.acting import EnvState, act, complete, hold, take_unsent
from services.agent_worker.settings import AgentSettings
from services.agent_worker.training import Trainer
from services.common import SLOTS, Shell

SILENT_AVERAGER_ROUNDS = 5  # weights sent this often with no θ⁻ back: say so, once


class AgentWorker:
    """Obs in → actions back at once, transitions to the replay → then train; θ⁻ rounds."""

    def __init__(self, s: AgentSettings, shell: Shell) -> None:
        self.s, self.shell = s, shell
        self.cfg = s.train_config()
        spec = net_spec(self.cfg)
        self.spatial_shape = spatial_shape(self.cfg)
        self.spec = WireSpec.of(spec)
        self.team = SlotTeam(self.cfg, spec, s.slots or self.cfg.slots, device=s.device)
        seed = s.seed if s.seed is not None else self.cfg.seed + zlib.crc32(shell.id.encode())
        self.rng = np.random.default_rng(seed)
        k = shell.keys
        self.insert_key = k.replay_insert(s.team)
        self.weights_key = k.weights(s.team, shell.id)
        self.envs: dict[str, EnvState] = {}
        self.last_round: int | None = None
        self.trainer = Trainer(
            shell, self.team, s.sample_timeout_s, s.not_yet_backoff_s, s.batches_per_query
        )
        self.obs = shell.subscribe("obs", k.obs_for_worker(shell.id), s.obs_queue)
        self.targets = shell.subscribe("target", k.target(s.team), maxsize=32)
        shell.counters.zero(
            "acts_sent", "obs_repeated", "transitions_pushed", "transitions_discarded", "updates",
            "updates_skipped", "sample_no_reply", "weights_sent", "weights_unmatched",
            "targets_applied",
        )
        shell.add_gauges(lambda: {
            SLOTS: self.team.n_slots, "target_version": self.team.target_version,
            "last_round": -1 if self.last_round is None else self.last_round,
        })
        self.state_path = None if s.state_dir is None else agent_state_path(s.state_dir, shell.id)
        self.restored = self.restore()
        self.next_save = time.monotonic() + s.state_every_s

    def run(self) -> int:
        self.fetch_target()
        self.shell.ready()
        # Membership of its team, apart from presence: the team's averager waits only for these.
        member = self.shell.keys.member(self.s.team, self.shell.id)
        self.shell.on_close(declare_alive(self.shell.session, member))
        while not self.shell.stopping:
            self.shell.wait(0 if self.trainer.can_train else 0.05)
            self.shell.poll_ctl()
            self.take_targets()
            for r in self.obs.drain():
                msg = self.shell.decode(ObsMsg, r)
                if msg is not None:
                    self.observe(r.key, msg)
            self.trainer.poll()
            if self.state_path is not None and time.monotonic() >= self.next_save:
                self.save_state()  # what a SIGKILL can lose: at most state_every_s of learning
        for state in self.envs.values():  # a clean stop loses no finished transition
            self.push(state)
        self.save_state()
        return 0

    # ---- resume state ------------------------------------------------------------------------
    def restore(self) -> bool:
        """Slots, optimizer, θ⁻ and rng from this worker's state file; False if none."""
        if self.state_path is None or not self.state_path.is_file():
            return False
        try:
            got = saved.restore(self.state_path, self.team, self.rng, team_id=self.s.team)
        except saved.StateMismatch as e:
            self.shell.log.error("%s", e)
            raise SystemExit(f"agent_worker: {e}") from None
        self.last_round, self.trainer.credit = got.last_round, got.credit
        self.shell.counters.set("updates", got.updates)  # run totals: the curve continues
        self.shell.counters.set("restored_slots", self.team.n_slots)
        self.shell.log.info("restored %d slots (θ⁻ v%d, %d updates) from %s", self.team.n_slots,
                            self.team.target_version, got.updates, self.state_path)
        return True

    def save_state(self) -> None:
        if self.state_path is None:
            return
        saved.save(self.state_path, self.team, self.rng, worker=self.shell.id, team_id=self.s.team,
                   last_round=self.last_round, credit=self.trainer.credit)
        self.next_save = time.monotonic() + self.s.state_every_s

    # ---- θ⁻ ----------------------------------------------------------------------------------
    def fetch_target(self) -> None:
        """The newest θ⁻ into every slot: joiners start where the team is (common start).

        A restored worker keeps its slots; a θ⁻ newer than its own is taken as in a round.
        """
        deadline = time.monotonic() + self.s.target_wait_s
        while not self.shell.stopping:
            key = self.shell.keys.target(self.s.team)
            for r in query(self.shell.session, key, timeout_s=1.0):
                if r.kind != "reply":  # zenoh's "Timeout" from a busy averager: no θ⁻ in it
                    continue
                msg = self.shell.decode(TargetMsg, r, track_seq=False)
                if msg is None:
                    continue
                if self.restored and msg.version <= self.team.target_version:
                    return
                if self._apply(r.key, msg, load_slots=not self.restored):
                    return
            if time.monotonic() >= deadline:
                break
            time.sleep(0.2)
        # Same preset, same seed: the slots already hold θ⁻ version 0 (or their restored θ).
        self.shell.log.warning("no θ⁻ from the averager; starting from the %s weights",
                               "restored" if self.restored else "initial")
        self.shell.counters.inc("target_fetch_failed")

    def take_targets(self) -> None:
        newest: tuple[str, TargetMsg] | None = None
        for r in self.targets.drain():
            msg = self.shell.decode(TargetMsg, r)
            if msg is not None and (newest is None or msg.version > newest[1].version):
                newest = (r.key, msg)
        if newest is not None and newest[1].version > self.team.target_version:
            self._apply(*newest, load_slots=False)

    def _apply(self, key: str, msg: TargetMsg, load_slots: bool) -> bool:
        if msg.spec != self.spec or msg.team != self.s.team:
            self.shell.reject(key, "wrong_spec", f"team {msg.team!r} spec {msg.spec!r}")
            return False
        flat = torch.from_numpy(np.array(msg.theta, dtype=np.float32))
        if load_slots:
            self.team.ensemble.load_flat_all(flat.to(self.team.device))
        self.team.set_target(flat, msg.version)
        self.shell.counters.inc("targets_applied")
        return True

    # ---- one env step --------------------------------------------------------------------
    def observe(self, key: str, msg: ObsMsg) -> None:
        parsed = self.shell.keys.parse(key)
        if parsed is None or parsed.env != msg.env or msg.run != self.s.run:
            return self.shell.reject(key, "wrong_env", f"env {msg.env!r} run {msg.run!r}")
        if msg.slots.size and int(msg.slots.max()) >= self.team.n_slots:
            return self.shell.reject(key, "bad_slot", f"slot {int(msg.slots.max())}")
        if tuple(msg.spatial_shape) != self.spatial_shape:
            return self.shell.reject(key, "wrong_shape", f"spatial {list(msg.spatial_shape)}")
        state = self.envs.setdefault(msg.env, EnvState())
        if state.repeats(msg):  # its answer was lost or late: the same actions again, nothing new
            self.shell.counters.inc("obs_repeated")
            held = state.pending  # what `hold` kept of that step: the bodies and actions sent
            if held.bodies.size:
                self.reply(msg, held.bodies, held.actions)
            return None
        # Actions first: the env (and every other worker) waits for them; the transitions
        # can go to the replay a moment later.
        decision = act(msg, self.team, self.rng)
        if decision.bodies.size:
            self.reply(msg, decision.bodies, decision.actions)
        batch, discarded = complete(state, msg)
        if discarded:
            self.shell.counters.inc("transitions_discarded", discarded)
        if batch is not None:
            state.unsent.append(batch)
            state.unsent_from = msg
        if len(state.unsent) >= self.s.push_every or msg.episode_done:
            self.push(state)
        hold(state, msg, decision)
        if msg.episode_done:
            del self.envs[msg.env]
        self.trainer.earn()
        self.publish_weights(msg.global_step)
        return None

    def push(self, state: EnvState) -> None:
        """One TransitionsMsg with every finished transition `state` holds (none: nothing)."""
        msg, batch = state.unsent_from, take_unsent(state)
        if msg is None or batch is None:
            return
        out = TransitionsMsg.trusted(
            **self.shell.stamp(self.insert_key), team=self.s.team, env=msg.env,
            episode=msg.episode, step=msg.step, global_step=msg.global_step,
            spatial_shape=msg.spatial_shape, batch=batch,
        )
        self.shell.publish(self.insert_key, out)
        self.shell.counters.inc("transitions_pushed", len(batch))

    def reply(self, msg: ObsMsg, bodies: np.ndarray, actions: np.ndarray) -> None:
        key = self.shell.keys.act(msg.env, self.shell.id)
        self.shell.publish(key, ActMsg.trusted(
            **self.shell.stamp(key), env=msg.env, episode=msg.episode, step=msg.step,
            body_ids=bodies, actions=actions.astype(np.int8),
        ))
        self.shell.counters.inc("acts_sent")

    def publish_weights(self, global_step: int) -> None:
        """Σθ of this worker's slots once per round r = global_step // τ."""
        rnd = global_step // self.cfg.target_every
        if self.last_round is None or rnd <= self.last_round:
            # A joiner's first round is the next one: its slots are θ⁻ of the current one.
            self.last_round = rnd if self.last_round is None else self.last_round
            return
        self.last_round = rnd
        pub = self.shell.pubs.get(self.weights_key, WeightsMsg.BLOCK, WeightsMsg.URGENT)
        if not matching(pub):  # no averager's subscription has reached this session
            self.shell.counters.inc("weights_unmatched")
            if self.shell.counters.get("weights_unmatched") == 1:
                self.shell.log.warning("round %d: no subscriber matches %s; the weights reach "
                                       "no averager", rnd, self.weights_key)
        theta = self.team.ensemble.sum_flat().detach().cpu().numpy().astype(np.float32)
        self.shell.publish(self.weights_key, WeightsMsg(
            **self.shell.stamp(self.weights_key), team=self.s.team, round=rnd,
            slot_count=self.team.n_slots, theta_sum=theta, spec=self.spec,
            checksum=crc32(theta),
        ))
        self.shell.counters.inc("weights_sent")
        sent = self.shell.counters.get("weights_sent")
        if sent == SILENT_AVERAGER_ROUNDS and self.shell.counters.get("targets_applied") == 0:
            self.shell.log.warning(
                "%d rounds of weights sent and no θ⁻ back: is team %s's target_averager "
                "running, on this router?", sent, self.s.team)


def run(settings: AgentSettings, shell: Shell) -> int:
    settings.apply_torch()
    return AgentWorker(settings, shell).run()
