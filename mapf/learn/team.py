"""A worker's share of a team: its slot networks, their optimizer, and the team's θ⁻."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from mapf.learn.acting import epsilon_greedy
from mapf.learn.dqn import SlotBatch, SlotLearner
from mapf.learn.ensemble import NetSpec, SlotEnsemble
from mapf.learn.inputs import input_tensor
from mapf.learn.presets import TrainConfig
from mapf.learn.replay import TransitionBatch
from mapf.learn.schedule import linear_lr


def ensemble_act(
    ensemble: SlotEnsemble, slots: np.ndarray, spatial: np.ndarray, features: np.ndarray,
    eps: float, rng: np.random.Generator,
) -> np.ndarray:
    """ε-greedy actions for bodies, each through its own slot's network, in one batched op
    (on the Q-values of DQN slots, on the logits of MADDPG's actors)."""
    if slots.size == 0:
        return np.zeros(0, dtype=np.int64)
    x = input_tensor(spatial, features).to(ensemble.device)
    q = ensemble.act_values(slots, x)  # slot ids stay numpy: act_values groups on the host
    return epsilon_greedy(q, eps, rng)


class SlotTeam:
    """Slots acting for bodies and learning from a shared replay; used by every runner."""

    def __init__(self, cfg: TrainConfig, spec: NetSpec, n_slots: int, device: str = "cpu"):
        self.cfg = cfg
        self.spec = spec
        self.device = torch.device(device)
        # One seed for every slot of the team (DESIGN §4): the mean stays a good network.
        self.ensemble = SlotEnsemble(spec, n_slots, seed=cfg.seed, device=device,
                                     common_init=cfg.common_init)
        self.learner = SlotLearner(
            self.ensemble,
            lr=cfg.lr,
            gamma=cfg.gamma,
            chunk_slots=cfg.chunk_slots,
            grad_clip=cfg.grad_clip,
            own_targets=cfg.own_targets,
        )
        self.learner.set_target(self.ensemble.mean_flat())
        self.target_version = 0

    @property
    def n_slots(self) -> int:
        return self.ensemble.n_slots

    @property
    def batch_transitions(self) -> int:
        """Transitions one update consumes: every slot gets its own batch."""
        return self.n_slots * self.cfg.batch_size

    @torch.no_grad()
    def act(
        self,
        slots: np.ndarray,
        spatial: np.ndarray,
        features: np.ndarray,
        eps: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """ε-greedy actions for bodies, each through its own slot's network."""
        return ensemble_act(self.ensemble, slots, spatial, features, eps, rng)

    def train(self, batch: TransitionBatch) -> dict[str, float]:
        """One gradient step for every slot; `batch` holds n_slots × batch_size transitions."""
        if len(batch) != self.batch_transitions:
            raise ValueError(f"expected {self.batch_transitions} transitions, got {len(batch)}")
        c = self.cfg
        lr = linear_lr(self.learner.n_updates, c.lr, c.lr_end, c.lr_decay_updates)
        for group in self.learner.optimizer.param_groups:
            group["lr"] = lr
        stats = self.learner.update(SlotBatch.from_transitions(batch, self.n_slots, self.device))
        return {**stats, "lr": lr}

    def set_target(self, flat: torch.Tensor, version: int) -> None:
        """Swap in a newer θ⁻ (older versions are ignored)."""
        if version > self.target_version or version == 0:
            flat = flat.to(self.device)
            self.learner.set_target(flat)
            self.ensemble.pull_toward(flat, self.cfg.slot_pull)
            self.target_version = version

    def average_target(self, version: int) -> None:
        """In-process averaging: θ⁻ := mean of this team's slots (Eq. 9); with own targets,
        each slot's target := a copy of itself instead."""
        if self.cfg.own_targets:
            self.learner.copy_targets()
            self.target_version = version
            return
        self.set_target(self.ensemble.mean_flat().detach(), version)

    def network(self) -> torch.Tensor | SlotEnsemble:
        """What evaluation drives bodies with: θ⁻, or with own targets (no one network) a
        copy of the slots."""
        if self.cfg.own_targets:
            return copy.deepcopy(self.ensemble).cpu()
        return self.target_flat()

    def target_flat(self) -> torch.Tensor:
        """θ⁻ (with own targets, the slots' mean at the last copy: for the record)."""
        return self.learner.target_flat.detach().cpu()

    def state_dict(self) -> dict[str, Any]:
        return {
            "ensemble": self.ensemble.state_dict(),
            "learner": self.learner.state_dict(),
            "target_version": self.target_version,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ensemble.load_state_dict(state["ensemble"])
        self.learner.load_state_dict(state["learner"])
        self.target_version = int(state["target_version"])
