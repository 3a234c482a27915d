"""env_worker: training episodes in lockstep with the agent workers that drive its bodies."""

from __future__ import annotations

import time
import zlib
from typing import Any

import numpy as np

from mapf.learn.schedule import linear_epsilon
from mapf.learn.world_setup import reset_training_episode, world_config
from mapf.service_state import env_state_path, load_json_state, save_json_state
from mapf.wire.messages import TargetMsg
from mapf.wire.pubsub import query
from mapf.world.grid import GridWorld
from services.common import Shell
from services.counters import Latencies
from services.env_worker.exchange import Exchange, StepObs
from services.env_worker.frames import FrameSender
from services.env_worker.settings import EnvSettings
from services.env_worker.workers import WorkerDirectory, assign_team_bodies


class EnvWorker:
    """Runs episodes; its episode counter drives ε, its step counter drives the θ⁻ rounds."""

    def __init__(self, s: EnvSettings, shell: Shell) -> None:
        self.s, self.shell = s, shell
        self.cfg = s.train_config()
        self.env_id = s.env_id or s.service_id
        # One team: the run's (MAPF_TEAM). Several: teams "0" … "N-1", one world, each team's
        # bodies driven only by that team's agent workers (DESIGN §4's isolation).
        self.teams = [s.team] if self.cfg.teams == 1 else [str(t) for t in range(self.cfg.teams)]
        self.missing_teams: tuple[str, ...] = ()  # teams last seen without an agent worker
        seed = s.seed if s.seed is not None else self.cfg.seed + zlib.crc32(self.env_id.encode())
        self.rng = np.random.default_rng(seed)
        self.world = GridWorld(world_config(self.cfg), seed=seed)
        self.directory = WorkerDirectory(
            shell.session, shell.keys, shell.rejections, s.worker_query_timeout_s
        )
        shell.on_close(self.directory)
        acts = shell.subscribe("act", shell.keys.act_for_env(self.env_id), s.act_queue)
        self.exchange = Exchange(
            shell, self.env_id, acts, self.directory, s.action_deadline_s, s.resend_after_s
        )
        self.frames = FrameSender(shell, self.env_id, s.team, s.frame_hz)
        self.episode = 0
        self.global_step = 0
        self.state_path = None if s.state_dir is None else env_state_path(s.state_dir, self.env_id)
        self.boundary = self._rng_states()  # the rngs as the next episode will find them
        shell.counters.zero(
            "episodes", "env_steps", "obs_sent", "acts_received", "missing_actions",
            "stale_acts", "waits_for_workers", "steps_without_live_workers", "obs_resent",
            "duplicate_acts",
        )
        self.step_latency = Latencies("step")  # one env step: obs out, actions in, world step
        shell.add_gauges(lambda: {
            "episode": self.episode, "global_step": self.global_step,
            "live_workers": len(self.directory.slots), **self.step_latency.gauges(),
        })

    def run(self) -> int:
        if not self.restore():
            self.global_step = self._resume_step()
        self.shell.ready()
        try:
            return self._episodes()
        finally:
            self.save_state()  # a clean stop (or a crash) keeps the last finished episode

    def _episodes(self) -> int:
        t_end = time.monotonic() + self.s.minutes * 60 if self.s.minutes else None
        while not self.shell.stopping:
            if self.s.max_episodes and self.episode >= self.s.max_episodes:
                break
            if t_end is not None and time.monotonic() >= t_end:
                break
            workers = self._wait_for_workers()
            if workers is not None:
                result = self.run_episode(workers)
                if result is not None:
                    self.save_state()  # first: a kill after the metrics loses no episode
                    self.shell.publish_metrics(episode_result=result)
        return 0

    # ---- resume state ----------------------------------------------------------------------
    def _rng_states(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state,
                "world_rng": self.world.rng.bit_generator.state}

    def restore(self) -> bool:
        """Episode, global step and rngs from the state file; False if there is none."""
        if self.state_path is None or not self.state_path.is_file():
            return False
        data = load_json_state(self.state_path)
        self.episode, self.global_step = int(data["episode"]), int(data["global_step"])
        self.rng.bit_generator.state = data["rng"]
        self.world.rng.bit_generator.state = data["world_rng"]
        self.boundary = self._rng_states()
        # Run totals, so the curve's env_steps and episodes continue rather than restart.
        self.shell.counters.set("episodes", self.episode)
        self.shell.counters.set("env_steps", self.global_step)
        self.shell.counters.set("restored_episodes", self.episode)
        self.shell.log.info("resumed at episode %d, global step %d from %s",
                            self.episode, self.global_step, self.state_path)
        return True

    def save_state(self) -> None:
        """The finished episodes, every step taken, and the rngs as of the last episode end:
        an episode a stop cut short is drawn again, as the in-process runner's checkpoint does."""
        if self.state_path is not None:
            save_json_state(self.state_path, {
                "env_id": self.env_id, "episode": self.episode,
                "global_step": self.global_step, **self.boundary,
            })

    def _resume_step(self) -> int:
        """Start the global step at θ⁻'s version × τ, so a restarted env keeps the rounds going."""
        replies = query(self.shell.session, self.shell.keys.target(self.teams[0]), timeout_s=2)
        for r in replies:
            msg = self.shell.rejections.decode(TargetMsg, r.key, r.payload)
            if msg is not None:
                return msg.version * self.cfg.target_every
        return 0

    def _wait_for_workers(self) -> list[dict[str, int]] | None:
        """Each team's ready workers ({worker: slots}), or None while some team has none."""
        self.shell.poll_ctl()
        self.exchange.discard_acts()  # late ones from the last episode: counted, not kept
        if len(self.teams) == 1:  # every agent worker of the run drives the one team
            by_team = [self.directory.ready()]
        else:
            ready = self.directory.ready_by_team(self.teams)
            by_team = [ready[t] for t in self.teams]
        if all(by_team):
            self.missing_teams = ()
            return by_team
        missing = tuple(t for t, w in zip(self.teams, by_team, strict=True) if not w)
        if len(self.teams) > 1 and missing != self.missing_teams:
            self.missing_teams = missing  # logged once each time the set changes
            self.shell.log.info("waiting for an agent worker of team(s) %s", ", ".join(missing))
        self.shell.counters.inc("waits_for_workers")
        self.shell.wait(0.5)
        return None

    def epsilon(self) -> float:
        c = self.cfg
        return linear_epsilon(self.episode, c.eps_start, c.eps_end, c.eps_decay_episodes)

    def run_episode(self, by_team: list[dict[str, int]]) -> dict[str, Any] | None:
        """One episode; None if a stop interrupted it."""
        eps = self.epsilon()
        obs = reset_training_episode(self.world, self.cfg, self.rng)
        n = self.world.n_agents
        offsets = [int(self.rng.integers(0, max(sum(w.values()), 1))) for w in by_team]
        names, owner, slots = assign_team_bodies(self.world.teams, by_team, offsets)
        rewards, terminal = np.zeros(n, np.float32), np.zeros(n, bool)
        reported = np.ones(n, bool)  # bodies that acted last step (all at step 0)
        team_reward = np.zeros(len(self.teams))
        total_reward, collisions, missing = 0.0, 0, 0
        while True:
            t0 = time.monotonic()
            active = ~self.world.committed
            step = StepObs(self.episode, self.world.t, self.global_step, eps, obs,
                           rewards, terminal, reported)
            actions, lost = self.exchange.step(step, names, owner, slots, active)
            if actions is None:
                return None
            missing += lost
            self.shell.poll_ctl()
            result = self.world.step(actions)
            self.global_step += 1
            self.shell.counters.inc("env_steps")
            self.step_latency.add(time.monotonic() - t0)
            # After the timed step: a frame (when due and watched) is never part of it.
            self.frames.maybe_send(self.world, self.episode, self.global_step, eps)
            # Covering every goal ends all futures (terminal); only the step limit bootstraps.
            terminal = result.committed | (result.done and not result.truncated)
            obs, rewards, reported = result.obs, result.rewards, active
            total_reward += float(result.rewards.sum())
            if len(self.teams) > 1:
                team_reward += np.bincount(self.world.teams, weights=result.rewards,
                                           minlength=len(self.teams))
            collisions += result.collisions
            if result.done:
                self.exchange.finish(
                    StepObs(self.episode, self.world.t, self.global_step, eps, obs,
                            rewards, terminal, reported),
                    names, owner, slots,
                )
                break
        self.episode += 1
        self.shell.counters.inc("episodes")
        self.boundary = self._rng_states()
        completion = self.world.completion()
        return {
            **self._team_results(team_reward),
            "env": self.env_id, "team": self.s.team, "episode": self.episode,
            "global_step": self.global_step,
            "epsilon": eps, "size": self.world.height, "agents": n, "steps": self.world.t,
            "completion": completion, "success": completion >= 0.85,
            "reward_per_agent": total_reward / max(n, 1), "collisions": collisions,
            "missing_actions": missing, "workers": len(names),
        }

    def _team_results(self, team_reward: np.ndarray) -> dict[str, float]:
        """team<t>_completion and team<t>_reward_per_agent with several teams (an episode
        result holds scalars only; the monitor folds them into the in-process lists)."""
        if len(self.teams) == 1:
            return {}
        bodies = np.bincount(self.world.teams, minlength=len(self.teams))
        out: dict[str, float] = {}
        for t, c in enumerate(self.world.team_completion()):
            out[f"team{t}_completion"] = float(c)
            out[f"team{t}_reward_per_agent"] = float(team_reward[t]) / max(int(bodies[t]), 1)
        return out


def run(settings: EnvSettings, shell: Shell) -> int:
    return EnvWorker(settings, shell).run()
