"""The centralised baseline: one lead network acts for every teammate from its local view."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mapf.learn.acting import epsilon_greedy
from mapf.learn.dqn import SlotBatch, double_dqn_target
from mapf.learn.ensemble import NetSpec, init_flat, q_forward
from mapf.learn.inputs import input_tensor
from mapf.learn.presets import TrainConfig
from mapf.learn.replay import TransitionBatch
from mapf.learn.schedule import linear_lr


class CentralTeam:
    """The paper's lead agent: one network (`spec.conv`: a 3×3 convolution over the view, then
    fully connected) computes the action of every teammate from that teammate's own view. It
    learns on the team's replay by double DQN against an ordinary target, copied from it every
    `target_every` env steps. An update takes as many transitions as a MAPF-DQN team's (slots
    × batch_size), so the two see the same data per update."""

    n_slots = 1

    def __init__(self, cfg: TrainConfig, spec: NetSpec, device: str = "cpu") -> None:
        if spec.conv is None:
            raise ValueError("the centralised baseline's net needs a convolution (spec.conv)")
        self.cfg, self.spec = cfg, spec
        self.device = torch.device(device)
        self.theta = nn.Parameter(init_flat(spec, cfg.seed, device))
        fused = self.device.type in ("cpu", "cuda")
        self.optimizer = torch.optim.Adam([self.theta], lr=cfg.lr, fused=fused)
        self.target = self.theta.detach().clone()
        self.target_version = 0
        self.n_updates = 0

    @property
    def batch_transitions(self) -> int:
        return self.cfg.slots * self.cfg.batch_size

    @torch.no_grad()
    def act(
        self, slots: np.ndarray, spatial: np.ndarray, features: np.ndarray, eps: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """ε-greedy actions for every body, all through the one network (`slots` unused)."""
        if spatial.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        x = input_tensor(spatial, features).to(self.device)
        return epsilon_greedy(q_forward(self.theta, self.spec, x), eps, rng)

    def train(self, batch: TransitionBatch) -> dict[str, float]:
        """One gradient step on `batch` (batch_transitions of the team's transitions)."""
        if len(batch) != self.batch_transitions:
            raise ValueError(f"expected {self.batch_transitions} transitions, got {len(batch)}")
        c = self.cfg
        lr = linear_lr(self.n_updates, c.lr, c.lr_end, c.lr_decay_updates)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        b = SlotBatch.from_transitions(batch, 1, self.device)
        obs, next_obs, actions = b.obs[0], b.next_obs[0], b.actions[0]
        with torch.no_grad():
            online = q_forward(self.theta, self.spec, next_obs)
            y = double_dqn_target(b.rewards[0], b.dones[0], online,
                                  q_forward(self.target, self.spec, next_obs), c.gamma)
        q_sa = q_forward(self.theta, self.spec, obs).gather(1, actions[:, None]).squeeze(1)
        loss = F.huber_loss(q_sa, y, delta=1.0)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = float(torch.linalg.vector_norm(self.theta.grad))
        if c.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_([self.theta], c.grad_clip)
        self.optimizer.step()
        self.n_updates += 1
        return {"loss": float(loss.detach()), "q_mean": float(q_sa.detach().mean()),
                "td_abs_mean": float((y - q_sa.detach()).abs().mean()), "grad_norm": grad_norm,
                "lr": lr}

    @torch.no_grad()
    def average_target(self, version: int) -> None:
        """The periodic target copy (the runner calls it every target_every env steps)."""
        self.target = self.theta.detach().clone()
        self.target_version = version

    def network(self) -> torch.Tensor:
        """The network evaluation drives bodies with: the lead network itself."""
        return self.target_flat()

    def target_flat(self) -> torch.Tensor:
        return self.theta.detach().cpu().clone()

    def state_dict(self) -> dict[str, Any]:
        return {"theta": self.theta.detach().cpu().clone(), "target": self.target.cpu().clone(),
                "optimizer": copy.deepcopy(self.optimizer.state_dict()),
                "target_version": self.target_version, "n_updates": self.n_updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        with torch.no_grad():
            self.theta.copy_(state["theta"])
        self.target = state["target"].to(self.device).clone()
        self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        self.target_version = int(state["target_version"])
        self.n_updates = int(state["n_updates"])
