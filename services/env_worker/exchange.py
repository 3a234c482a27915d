"""One env step over the wire: an ObsMsg per agent worker out, their ActMsgs in by a deadline."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mapf.learn.acting import isin_ids
from mapf.learn.inputs import pack_spatial
from mapf.wire.messages import ActMsg, ObsMsg
from mapf.wire.pubsub import BoundedSubscriber
from mapf.world.grid import STAY, Observation
from services.common import Shell
from services.env_worker.workers import WorkerDirectory


@dataclass
class StepObs:
    """What the env tells the workers at one step (arrays indexed by body)."""

    episode: int
    step: int
    global_step: int
    epsilon: float
    obs: Observation
    rewards: np.ndarray  # what the previous actions earned
    terminal: np.ndarray  # committed | (done and not truncated), as LocalRunner computes it
    reported: np.ndarray  # bool: bodies in the messages (those that acted last step)


class ResendTimer:
    """When to send a late worker its obs again: a lost obs or act costs this, not the deadline.

    The first resend comes after `floor_s`, or 4× the recent time a step's actions took if
    that is longer (a big team's update can hold its actions back without anything lost);
    each later one after twice the previous wait.
    """

    def __init__(self, floor_s: float) -> None:
        self.floor_s = floor_s
        self.typical_s = 0.0  # moving average over steps whose actions all came, none resent

    def first_s(self) -> float:
        return max(self.floor_s, 4.0 * self.typical_s)

    def took(self, seconds: float) -> None:
        self.typical_s += 0.05 * (seconds - self.typical_s)


class Exchange:
    """Publishes observations and gathers actions; a dead or silent worker's bodies STAY."""

    def __init__(
        self, shell: Shell, env: str, acts: BoundedSubscriber, directory: WorkerDirectory,
        deadline_s: float, resend_after_s: float,
    ) -> None:
        self.shell, self.env, self.acts = shell, env, acts
        self.directory, self.deadline_s = directory, deadline_s
        self.resend = ResendTimer(resend_after_s)
        self._warned: set[str] = set()  # workers whose first miss was logged
        self._sent: dict[str, tuple[str, ObsMsg]] = {}  # this step's obs, by worker
        self._owed: set[str] = set()  # workers asked for actions this step

    def step(
        self, st: StepObs, names: list[str], owner: np.ndarray, slots: np.ndarray,
        active: np.ndarray,
    ) -> tuple[np.ndarray | None, int]:
        """(actions for every body, how many were missing); actions None if stopping."""
        expect = self._publish(st, names, owner, slots, final=False, active=active)
        self._owed = set(expect)
        actions = np.full(owner.shape[0], STAY, dtype=np.int64)
        if not self._gather(st, expect, actions):
            return None, 0
        missing = sum(int(b.size) for b in expect.values())
        if missing:
            self.shell.counters.inc("missing_actions", missing)
            self._warn(st, expect)
        return actions, missing

    def _warn(self, st: StepObs, expect: dict[str, np.ndarray]) -> None:
        """Log each worker's first miss (which one, when): a lost step is otherwise just a count."""
        for worker, bodies in expect.items():
            if worker in self._warned or len(self._warned) >= 10_000:
                continue
            self._warned.add(worker)
            alive = "alive" if worker in self.directory.live() else "gone"
            self.shell.log.warning(
                "no actions from %s (%s) for %d bodies within %.1fs at episode %d step %d: "
                "they stay; further misses only counted (missing_actions)",
                worker, alive, bodies.size, self.deadline_s, st.episode, st.step,
            )

    def finish(
        self, st: StepObs, names: list[str], owner: np.ndarray, slots: np.ndarray
    ) -> None:
        """The episode's last message: completes the workers' transitions, asks for nothing."""
        self._publish(st, names, owner, slots, final=True, active=None)

    def discard_acts(self) -> None:
        """Decode (so malformed ones are counted) and drop whatever actions are queued."""
        for r in self.acts.drain():
            if self.shell.decode(ActMsg, r) is not None:
                self.shell.counters.inc("stale_acts")

    def _publish(
        self, st: StepObs, names: list[str], owner: np.ndarray, slots: np.ndarray,
        final: bool, active: np.ndarray | None,
    ) -> dict[str, np.ndarray]:
        """Send each worker its reported bodies; {worker: bodies it must act for}."""
        expect: dict[str, np.ndarray] = {}
        self._sent.clear()
        for i, worker in enumerate(names):
            bodies = np.flatnonzero(st.reported & (owner == i))
            if bodies.size == 0:
                continue
            key = self.shell.keys.obs(self.env, worker)
            msg = ObsMsg.trusted(
                **self.shell.stamp(key), run=self.shell.settings.run, env=self.env,
                episode=st.episode, step=st.step, global_step=st.global_step,
                epsilon=st.epsilon, body_ids=bodies, slots=slots[bodies],
                obs=pack_spatial(st.obs.spatial[bodies]),
                spatial_shape=tuple(st.obs.spatial.shape[1:]),
                features=st.obs.features[bodies], rewards=st.rewards[bodies],
                dones=st.terminal[bodies], episode_done=final,
            )
            self._sent[worker] = (key, msg)
            if active is not None and active[bodies].any():
                expect[worker] = bodies[active[bodies]]
        # All built first, then sent together: zenoh's thread wakes once a step, not per worker.
        self.shell.pubs.publish_all(self._sent.values())
        self.shell.counters.inc("obs_sent", len(self._sent))
        return expect

    def _gather(self, st: StepObs, expect: dict[str, np.ndarray], actions: np.ndarray) -> bool:
        """Fill `actions` from ActMsgs until all came, the deadline, or every sender is dead.

        Entries of `expect` are removed as they arrive; False if a stop interrupted. A worker
        still owing actions when the resend timer fires gets its obs again (zenoh drops a put
        rather than wait on a full queue, and delivery is only hop by hop).
        """
        start = time.monotonic()
        deadline = start + self.deadline_s
        gap = self.resend.first_s()
        resend_at, resent = start + gap, False
        while expect:
            for r in self.acts.drain():
                msg = self.shell.decode(ActMsg, r)
                if msg is not None:
                    self._take(r.key, msg, st, expect, actions)
            if not expect:
                break
            live = self.directory.live()
            if not any(w in live for w in expect):
                self.shell.counters.inc("steps_without_live_workers")
                break
            now = time.monotonic()
            if now >= resend_at:
                self._resend([w for w in expect if w in live])
                gap *= 2.0
                resend_at, resent = now + gap, True
            left = deadline - now
            if left <= 0 or self.shell.stopping:
                break
            # One wake-up when every owed ActMsg is in (a worker sends one a step), not one each.
            if not self.acts.wake_when(len(expect)):
                self.shell.wait(min(left, resend_at - now, 0.05))
        if not expect and not resent:
            # Only steps with no resend: a resend's wait in the average would lengthen the
            # next wait, and so on without end while messages keep being lost.
            self.resend.took(time.monotonic() - start)
        return not self.shell.stopping

    def _resend(self, workers: list[str]) -> None:
        """This step's obs again, freshly stamped: an agent worker answers a repeat at once."""
        for worker in workers:
            key, msg = self._sent[worker]
            self.shell.publish(key, msg.model_copy(update=dict(self.shell.stamp(key))))
            self.shell.counters.inc("obs_resent")

    def _take(
        self, key: str, msg: ActMsg, st: StepObs, expect: dict[str, np.ndarray],
        actions: np.ndarray,
    ) -> None:
        parsed = self.shell.keys.parse(key)
        worker = parsed.worker if parsed is not None else None
        if msg.env != self.env or msg.episode != st.episode or msg.step != st.step:
            self.shell.counters.inc("stale_acts")
            return
        want = expect.get(worker or "")
        if want is None and worker in self._owed:  # the answer to a resent obs, or its twin
            self.shell.counters.inc("duplicate_acts")
            return
        if want is None or not isin_ids(msg.body_ids, want).all():
            self.shell.reject(key, "unexpected_bodies", f"step {msg.step}")
            return
        actions[msg.body_ids] = msg.actions
        self.shell.counters.inc("acts_received")
        rest = want[~isin_ids(want, msg.body_ids)]
        if rest.size:
            expect[str(worker)] = rest
        else:
            del expect[str(worker)]
