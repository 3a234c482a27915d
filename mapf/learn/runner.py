"""The in-process runner: world, slots, replay and θ⁻ averaging wired by direct calls (no zenoh)."""

from __future__ import annotations

import math
import pickle
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mapf.learn.acting import PendingTransitions, round_robin_slots
from mapf.learn.convnet import ConvSpec
from mapf.learn.ensemble import NetSpec
from mapf.learn.evaluate import Network
from mapf.learn.maddpg_data import JointReplay, joint_batch, nearest_teammates
from mapf.learn.methods import load_replay, make_replay, make_team
from mapf.learn.presets import TrainConfig
from mapf.learn.replay import ReplayTable, TransitionBatch
from mapf.learn.schedule import linear_epsilon
from mapf.learn.slot_replay import SlotReplay
from mapf.learn.world_setup import (
    feature_count,
    reset_training_episode,
    spatial_shape,
    world_config,
)
from mapf.world.grid import N_ACTIONS, GridWorld


def net_spec(cfg: TrainConfig) -> NetSpec:
    """Input size follows the view: both frames' channels plus the feature vector; the
    centralised baseline's net convolves the view first."""
    frames, channels, side, _ = spatial_shape(cfg)
    conv = (ConvSpec(frames * channels, side, cfg.conv_filters)
            if cfg.method == "centralised" else None)
    return NetSpec(math.prod(spatial_shape(cfg)) + feature_count(cfg), N_ACTIONS,
                   tuple(cfg.hidden), conv)


class LocalRunner:
    """Trains one team in this process, an episode at a time; the caller owns time and I/O."""

    def __init__(self, cfg: TrainConfig, device: str = "cpu") -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        torch.manual_seed(cfg.seed)
        self.world = GridWorld(world_config(cfg), seed=cfg.seed)
        self.spec = net_spec(cfg)
        self.team = make_team(cfg, self.spec, device=device)
        self.replay = make_replay(cfg)
        self.episode = 0
        self.env_steps = 0
        self.updates = 0
        self._update_credit = 0.0

    def epsilon(self) -> float:
        c = self.cfg
        return linear_epsilon(self.episode, c.eps_start, c.eps_end, c.eps_decay_episodes)

    def _train_after_step(self) -> dict[str, float]:
        """Updates per env step, fractional ones carried over; none before the replay gate opens."""
        self._update_credit += self.cfg.updates_per_step
        stats: dict[str, float] = {}
        if self.replay.size < self.cfg.min_replay:
            self._update_credit = min(self._update_credit, 1.0)
            return stats
        while self._update_credit >= 1.0:
            self._update_credit -= 1.0
            stats = self.team.train(self.replay.sample(self.team.batch_transitions))
            self.updates += 1
        return stats

    def _after_env_step(self) -> None:
        self.env_steps += 1
        if self.env_steps % self.cfg.target_every == 0:
            self.team.average_target(self.env_steps // self.cfg.target_every)

    def _neighbours(self) -> np.ndarray | None:
        """MADDPG: each body's nearest teammates now (its critic sees them); else None."""
        if self.cfg.method != "maddpg":
            return None
        return nearest_teammates(self.world.positions, self.cfg.maddpg_neighbours)

    def _store(self, batch: TransitionBatch | None, slots: np.ndarray) -> None:
        """The step's transitions into the replay (a slot's own table if each has one)."""
        if batch is None:
            return
        if isinstance(self.replay, SlotReplay):
            self.replay.insert(batch, slots)
        elif isinstance(self.replay, ReplayTable):
            self.replay.insert(batch)

    def run_episode(self) -> dict[str, Any]:
        """One training episode; returns its metrics."""
        eps = self.epsilon()
        obs = reset_training_episode(self.world, self.cfg, self.rng)
        n = self.world.n_agents
        slots = round_robin_slots(n, self.team.n_slots)
        pending = PendingTransitions()
        actions = np.zeros(n, dtype=np.int64)
        reward, collisions, steps = 0.0, 0, 0
        losses: list[float] = []
        q_means: list[float] = []
        while True:
            active = np.flatnonzero(~self.world.committed)
            actions[:] = 0
            actions[active] = self.team.act(
                slots[active], obs.spatial[active], obs.features[active], eps, self.rng
            )
            pending.hold(active, obs.spatial[active], obs.features[active], actions[active])
            neighbours = self._neighbours()
            result = self.world.step(actions)
            # Covering every goal ends all futures (terminal); only the step limit bootstraps.
            terminal = result.committed | (result.done and not result.truncated)
            if isinstance(self.replay, JointReplay):
                pending.clear()
                if active.size and neighbours is not None:
                    self.replay.insert(joint_batch(
                        active, neighbours, (obs.spatial, obs.features),
                        (result.obs.spatial, result.obs.features), actions, slots,
                        result.rewards, terminal))
            else:
                self._store(pending.complete(result.obs.spatial, result.obs.features,
                                             result.rewards, terminal), slots[active])
            self._after_env_step()
            stats = self._train_after_step()
            if stats:
                losses.append(stats.get("loss", float("nan")))
                q_means.append(stats.get("q_mean", float("nan")))
            reward += float(result.rewards.sum())
            collisions += result.collisions
            steps += 1
            obs = result.obs
            if result.done:
                break
        self.episode += 1
        completion = self.world.completion()
        return {
            "episode": self.episode,
            "env_steps": self.env_steps,
            "updates": self.updates,
            "epsilon": eps,
            "size": self.world.height,
            "agents": n,
            "steps": steps,
            "completion": completion,
            "success": float(completion >= 0.85),
            "reward_per_agent": reward / max(n, 1),
            "collisions": collisions,
            "loss": float(np.mean(losses)) if losses else None,
            "q_mean": float(np.mean(q_means)) if q_means else None,
            "replay_size": self.replay.size,
            "target_version": self.team.target_version,
        }

    # Checkpoints: slots, θ⁻, optimizer, replay, counters and rng — enough to resume exactly.
    def save_checkpoint(self, path: Path) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        torch.save(self.team.state_dict(), tmp / "team.pt")
        self.replay.save(tmp / "replay.npz")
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
        self.team.load_state_dict(torch.load(path / "team.pt", map_location=self.team.device))
        self.replay = load_replay(self.cfg, path / "replay.npz")
        with open(path / "state.pkl", "rb") as fh:
            state = pickle.load(fh)
        self.episode = state["episode"]
        self.env_steps = state["env_steps"]
        self.updates = state["updates"]
        self._update_credit = state["update_credit"]
        self.rng.bit_generator.state = state["rng"]
        self.world.rng.bit_generator.state = state["world_rng"]

    def network(self) -> Network:
        """What evaluation drives bodies with now: θ⁻ (the lead net for centralised), or a
        copy of the slots (actors) where there is no one network."""
        return self.team.network()

    def target_flat(self) -> torch.Tensor:
        """The team's θ⁻ as a flat vector (the lead net; the slots' mean where no θ⁻)."""
        return self.team.target_flat()
