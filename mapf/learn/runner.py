"""The in-process runner: world, slots, replay and θ⁻ averaging wired by direct calls (no zenoh)."""

from __future__ import annotations

import math
import pickle
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mapf.learn.acting import PendingTransitions
from mapf.learn.convnet import ConvSpec
from mapf.learn.ensemble import NetSpec
from mapf.learn.evaluate import Network
from mapf.learn.maddpg_data import JointReplay, joint_batch, nearest_teammates
from mapf.learn.methods import Replay, Team, load_replay, make_replay, make_team
from mapf.learn.presets import TrainConfig
from mapf.learn.schedule import linear_epsilon
from mapf.learn.slot_replay import SlotReplay
from mapf.learn.world_setup import (
    feature_count,
    reset_training_episode,
    spatial_shape,
    world_config,
)
from mapf.world.grid import N_ACTIONS, GridWorld, Observation, StepResult


def net_spec(cfg: TrainConfig) -> NetSpec:
    """Input size follows the view: both frames' channels plus the feature vector; the
    centralised baseline's net convolves the view first."""
    frames, channels, side, _ = spatial_shape(cfg)
    conv = (ConvSpec(frames * channels, side, cfg.conv_filters)
            if cfg.method == "centralised" else None)
    return NetSpec(math.prod(spatial_shape(cfg)) + feature_count(cfg), N_ACTIONS,
                   tuple(cfg.hidden), conv)


@dataclass
class TeamUnit:
    """One team's learning state in the runner: what learns, its replay, its held step."""

    team: Team
    replay: Replay
    pending: PendingTransitions = field(default_factory=PendingTransitions)


def team_slots(body_team: np.ndarray, n_slots: int) -> np.ndarray:
    """Each body's slot in its own team: round-robin over the team's bodies in order."""
    rank = np.zeros(body_team.shape[0], dtype=np.int64)
    for t in np.unique(body_team):  # a loop over teams, vectorised over bodies
        mine = body_team == t
        rank[mine] = np.arange(int(mine.sum()))
    return rank % n_slots


class LocalRunner:
    """Trains the run's teams in this process, an episode at a time; the caller owns time and
    I/O. Each team has its own slots, replay and θ⁻ (DESIGN §4); `team`/`replay` are team 0's."""

    def __init__(self, cfg: TrainConfig, device: str = "cpu") -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        torch.manual_seed(cfg.seed)
        self.world = GridWorld(world_config(cfg), seed=cfg.seed)
        self.spec = net_spec(cfg)
        self.units = [TeamUnit(make_team(cfg, self.spec, device=device), make_replay(cfg))
                      for _ in range(cfg.teams)]
        self.episode = 0
        self.env_steps = 0
        self.updates = 0
        self._update_credit = 0.0

    @property
    def team(self) -> Team:
        return self.units[0].team

    @property
    def replay(self) -> Replay:
        return self.units[0].replay

    def epsilon(self) -> float:
        c = self.cfg
        return linear_epsilon(self.episode, c.eps_start, c.eps_end, c.eps_decay_episodes)

    def _train_after_step(self) -> dict[str, float]:
        """Updates per env step, fractional ones carried over; none before the replay gate opens
        (every team's). Each update trains every team once; the stats are the teams' mean."""
        self._update_credit += self.cfg.updates_per_step
        stats: dict[str, float] = {}
        if min(u.replay.size for u in self.units) < self.cfg.min_replay:
            self._update_credit = min(self._update_credit, 1.0)
            return stats
        while self._update_credit >= 1.0:
            self._update_credit -= 1.0
            per_team = [u.team.train(u.replay.sample(u.team.batch_transitions))
                        for u in self.units]
            stats = {k: float(np.mean([s[k] for s in per_team])) for k in per_team[0]}
            self.updates += 1
        return stats

    def _after_env_step(self) -> None:
        self.env_steps += 1
        if self.env_steps % self.cfg.target_every == 0:
            for unit in self.units:
                unit.team.average_target(self.env_steps // self.cfg.target_every)

    def _neighbours(self, members: list[np.ndarray]) -> np.ndarray | None:
        """MADDPG: each body's nearest teammates now (its critic sees them); else None."""
        if self.cfg.method != "maddpg":
            return None
        m = self.cfg.maddpg_neighbours
        out = np.full((self.world.n_agents, m), -1, dtype=np.int64)
        positions = self.world.positions
        for bodies in members:  # a loop over teams, vectorised over bodies
            near = nearest_teammates(positions[bodies], m)
            out[bodies] = np.where(near >= 0, bodies[np.maximum(near, 0)], -1)
        return out

    def _store(
        self, unit: TeamUnit, active: np.ndarray, slots: np.ndarray, obs: Observation,
        actions: np.ndarray, neighbours: np.ndarray | None, result: StepResult,
        terminal: np.ndarray,
    ) -> None:
        """The step's transitions of `unit`'s bodies `active` into its replay (a slot's own
        table if each has one; MADDPG's with the neighbours' views and actions)."""
        if isinstance(unit.replay, JointReplay):
            unit.pending.clear()
            if active.size and neighbours is not None:
                unit.replay.insert(joint_batch(
                    active, neighbours, (obs.spatial, obs.features),
                    (result.obs.spatial, result.obs.features), actions, slots,
                    result.rewards, terminal))
            return
        batch = unit.pending.complete(result.obs.spatial, result.obs.features, result.rewards,
                                      terminal)
        if batch is None:
            return
        if isinstance(unit.replay, SlotReplay):
            unit.replay.insert(batch, slots[active])
        else:
            unit.replay.insert(batch)

    def run_episode(self) -> dict[str, Any]:
        """One training episode; returns its metrics."""
        eps = self.epsilon()
        obs = reset_training_episode(self.world, self.cfg, self.rng)
        n, body_team = self.world.n_agents, self.world.teams
        members = [np.flatnonzero(body_team == t) for t in range(self.cfg.teams)]
        slots = team_slots(body_team, self.team.n_slots)
        actions = np.zeros(n, dtype=np.int64)
        rewards = np.zeros(self.cfg.teams)
        collisions, steps = 0, 0
        losses: list[float] = []
        q_means: list[float] = []
        while True:
            free = ~self.world.committed
            actions[:] = 0
            acting = []
            for unit, bodies in zip(self.units, members, strict=True):  # a loop over teams
                active = bodies[free[bodies]]
                actions[active] = unit.team.act(
                    slots[active], obs.spatial[active], obs.features[active], eps, self.rng
                )
                unit.pending.hold(active, obs.spatial[active], obs.features[active],
                                  actions[active])
                acting.append(active)
            neighbours = self._neighbours(members)
            result = self.world.step(actions)
            # Covering every goal ends all futures (terminal); only the step limit bootstraps.
            terminal = result.committed | (result.done and not result.truncated)
            for unit, active in zip(self.units, acting, strict=True):
                self._store(unit, active, slots, obs, actions, neighbours, result, terminal)
            self._after_env_step()
            stats = self._train_after_step()
            if stats:
                losses.append(stats.get("loss", float("nan")))
                q_means.append(stats.get("q_mean", float("nan")))
            for t, bodies in enumerate(members):  # float32 sums, as the one-team metric was
                rewards[t] += float(result.rewards[bodies].sum())
            collisions += result.collisions
            steps += 1
            obs = result.obs
            if result.done:
                break
        self.episode += 1
        return self._metrics(eps, n, steps, rewards, collisions, losses, q_means, members)

    def _metrics(
        self, eps: float, n: int, steps: int, rewards: np.ndarray, collisions: int,
        losses: list[float], q_means: list[float], members: list[np.ndarray],
    ) -> dict[str, Any]:
        completion = self.world.completion()
        metrics: dict[str, Any] = {
            "episode": self.episode,
            "env_steps": self.env_steps,
            "updates": self.updates,
            "epsilon": eps,
            "size": self.world.height,
            "agents": n,
            "steps": steps,
            "completion": completion,
            "success": float(completion >= 0.85),
            "reward_per_agent": float(rewards.sum()) / max(n, 1),
            "collisions": collisions,
            "loss": float(np.mean(losses)) if losses else None,
            "q_mean": float(np.mean(q_means)) if q_means else None,
            "replay_size": self.replay.size,
            "target_version": self.team.target_version,
        }
        if self.cfg.teams > 1:  # each team's completion and reward (the paper's Figs. 5-7)
            metrics["team_completion"] = [float(c) for c in self.world.team_completion()]
            metrics["team_reward_per_agent"] = [
                float(r) / max(b.size, 1) for r, b in zip(rewards, members, strict=True)]
        return metrics

    # Checkpoints: slots, θ⁻, optimizer, replay, counters and rng — enough to resume exactly.
    def save_checkpoint(self, path: Path) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for t, unit in enumerate(self.units):
            torch.save(unit.team.state_dict(), tmp / _team_file("team", t, ".pt"))
            unit.replay.save(tmp / _team_file("replay", t, ".npz"))
        state = {
            "episode": self.episode,
            "env_steps": self.env_steps,
            "updates": self.updates,
            "update_credit": self._update_credit,
            "rng": self.rng.bit_generator.state,
            "world_rng": self.world.rng.bit_generator.state,
        }
        with open(tmp / "state.pkl", "wb") as fh:
            pickle.dump(state, fh)
        (tmp / "DONE").write_text("ok\n")
        old = path.with_name(path.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        if path.exists():
            path.rename(old)
        tmp.rename(path)
        shutil.rmtree(old, ignore_errors=True)

    def load_checkpoint(self, path: Path) -> None:
        path = Path(path)
        if not (path / "DONE").is_file():
            raise FileNotFoundError(f"no complete checkpoint at {path}")
        for t, unit in enumerate(self.units):
            state = torch.load(path / _team_file("team", t, ".pt"), map_location=unit.team.device)
            unit.team.load_state_dict(state)
            unit.replay = load_replay(self.cfg, path / _team_file("replay", t, ".npz"))
        with open(path / "state.pkl", "rb") as fh:
            state = pickle.load(fh)
        self.episode = state["episode"]
        self.env_steps = state["env_steps"]
        self.updates = state["updates"]
        self._update_credit = state["update_credit"]
        self.rng.bit_generator.state = state["rng"]
        self.world.rng.bit_generator.state = state["world_rng"]

    def network(self) -> Network:
        """What evaluation drives team 0's bodies with now: θ⁻ (the lead net for centralised),
        or a copy of the slots (actors) where there is no one network."""
        return self.team.network()

    def networks(self) -> list[Network]:
        """The same for every team."""
        return [unit.team.network() for unit in self.units]

    def target_flat(self) -> torch.Tensor:
        """The team's θ⁻ as a flat vector (the lead net; the slots' mean where no θ⁻)."""
        return self.team.target_flat()


def _team_file(stem: str, team: int, suffix: str) -> str:
    """Team 0's checkpoint files keep the one-team names (team.pt, replay.npz); team t's add t."""
    return f"{stem}{team if team else ''}{suffix}"

