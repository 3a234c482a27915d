"""The MADDPG baseline with discrete actions: an actor and a critic per slot, the critic seeing
the acting body's view and action with those of its M nearest teammates."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from mapf.learn.ensemble import NetSpec, SlotEnsemble
from mapf.learn.inputs import input_tensor
from mapf.learn.maddpg_data import JointBatch
from mapf.learn.presets import TrainConfig
from mapf.learn.schedule import linear_lr
from mapf.learn.team import ensemble_act

LOGIT_PENALTY = 1e-3  # MADDPG's reference code: keeps the actor's logits from running away


class MaddpgTeam:
    """Per slot: an actor (view → 5 logits, Gumbel-softmax in its update) and a centralised
    critic Q(x₀, a₀, x₁, a₁, …, x_M, a_M) over the acting body and its M nearest teammates
    (the paper's joint critic cannot take hundreds of agents), with target actors and
    critics moved by soft updates of rate `maddpg_tau`. Bodies act ε-greedily on the logits,
    under the same ε schedule as MAPF-DQN."""

    def __init__(self, cfg: TrainConfig, spec: NetSpec, device: str = "cpu") -> None:
        self.cfg, self.spec, self.m = cfg, spec, cfg.maddpg_neighbours
        self.device = torch.device(device)
        n_in = (1 + self.m) * (spec.obs_dim + spec.n_actions)
        self.actors = SlotEnsemble(spec, cfg.slots, seed=cfg.seed, device=device)
        self.critics = SlotEnsemble(NetSpec(n_in, 1, spec.hidden), cfg.slots, seed=cfg.seed + 1,
                                    device=device)
        self.target_actors = copy.deepcopy(self.actors).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        fused = self.device.type in ("cpu", "cuda")
        self.actor_opt = torch.optim.Adam(self.actors.parameters(), lr=cfg.lr, fused=fused)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=cfg.lr, fused=fused)
        self.noise = torch.Generator().manual_seed(cfg.seed)
        self.target_version = 0
        self.n_updates = 0

    @property
    def n_slots(self) -> int:
        return self.actors.n_slots

    @property
    def batch_transitions(self) -> int:
        return self.n_slots * self.cfg.batch_size

    @torch.no_grad()
    def act(
        self, slots: np.ndarray, spatial: np.ndarray, features: np.ndarray, eps: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        return ensemble_act(self.actors, slots, spatial, features, eps, rng)

    def _inputs(self, spatial: np.ndarray, features: np.ndarray) -> torch.Tensor:
        """(S, B, 1+M, D) network inputs of a slot-major joint batch."""
        n, g = features.shape[:2]
        x = input_tensor(spatial.reshape(n * g, *spatial.shape[2:]), features.reshape(n * g, -1))
        return x.to(self.device).view(self.n_slots, -1, g, x.shape[1])

    def _critic_in(self, x: torch.Tensor, onehot: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, onehot], dim=3).flatten(2)  # (S, B, (1+M)·(D+A))

    def train(self, batch: JointBatch) -> dict[str, float]:
        """One critic step and one actor step for every slot, on its own rows (slot-major)."""
        if len(batch) != self.batch_transitions:
            raise ValueError(f"expected {self.batch_transitions} transitions, got {len(batch)}")
        c, s, a_n = self.cfg, self.n_slots, self.spec.n_actions
        lr = linear_lr(self.n_updates, c.lr, c.lr_end, c.lr_decay_updates)
        for opt in (self.actor_opt, self.critic_opt):
            for group in opt.param_groups:
                group["lr"] = lr
        dev = self.device
        present = torch.from_numpy(batch.present).to(dev).view(s, -1, 1 + self.m, 1).float()
        x = self._inputs(batch.spatial, batch.features)
        actions = torch.from_numpy(batch.actions).to(dev).view(s, -1, 1 + self.m)
        onehot = F.one_hot(actions, a_n).float() * present
        rewards = torch.from_numpy(batch.rewards).to(dev).view(s, -1)
        not_done = 1.0 - torch.from_numpy(batch.dones).to(dev).view(s, -1).float()
        with torch.no_grad():  # y = r + γ(1−d)·Q′(s′, μ′(s′)) with every member's target actor
            nx = self._inputs(batch.next_spatial, batch.next_features)
            flat_slots = batch.slots.reshape(-1)
            logits = self.target_actors.act_values(flat_slots, nx.reshape(-1, nx.shape[3]))
            next_a = F.one_hot(logits.argmax(1), a_n).float().view_as(onehot) * present
            q_next = self.target_critics(self._critic_in(nx, next_a)).squeeze(2)
            y = rewards + c.gamma * not_done * q_next
        q = self.critics(self._critic_in(x, onehot)).squeeze(2)
        critic_loss = F.huber_loss(q, y, reduction="none").mean(1).sum()
        self._step(self.critic_opt, self.critics, critic_loss)
        own_logits = self.actors(x[:, :, 0])  # (S, B, A)
        own = self._gumbel_one_hot(own_logits)
        joint = torch.cat([own[:, :, None], onehot[:, :, 1:]], dim=2)
        q_pi = self.critics(self._critic_in(x, joint)).squeeze(2)
        actor_loss = (-q_pi.mean(1) + LOGIT_PENALTY * own_logits.square().mean((1, 2))).sum()
        self._step(self.actor_opt, self.actors, actor_loss)
        self._soft_update()
        self.n_updates += 1
        return {"loss": float(critic_loss.detach()) / s, "q_mean": float(q.detach().mean()),
                "actor_loss": float(actor_loss.detach()) / s, "lr": lr}

    def _gumbel_one_hot(self, logits: torch.Tensor) -> torch.Tensor:
        """Hard Gumbel-softmax (τ = 1), straight-through: a one-hot sample that carries the
        soft sample's gradient. Its noise comes from the team's own generator, so a resumed
        run draws what the uninterrupted one would have."""
        u = torch.rand(logits.shape, generator=self.noise).to(logits.device)
        soft = torch.softmax(logits - torch.log(-torch.log(u.clamp_min(1e-20))), dim=-1)
        hard = F.one_hot(soft.argmax(-1), logits.shape[-1]).to(soft.dtype)
        return hard - soft.detach() + soft

    def _step(self, opt: torch.optim.Optimizer, nets: SlotEnsemble, loss: torch.Tensor) -> None:
        """Gradients of `loss` for `nets` only (the actor's loss reaches the critics too)."""
        params = list(nets.parameters())
        for p, g in zip(params, torch.autograd.grad(loss, params), strict=True):
            p.grad = g
        if self.cfg.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(params, self.cfg.grad_clip)
        opt.step()

    @torch.no_grad()
    def _soft_update(self) -> None:
        tau = self.cfg.maddpg_tau
        for online, target in ((self.actors, self.target_actors),
                               (self.critics, self.target_critics)):
            for p, t in zip(online.parameters(), target.parameters(), strict=True):
                t.lerp_(p, tau)

    def average_target(self, version: int) -> None:
        """Nothing to average: the targets follow by soft updates; only the round is counted."""
        self.target_version = version

    def network(self) -> SlotEnsemble:
        """What evaluation drives bodies with: the actors, round-robin (greedy on the logits)."""
        return copy.deepcopy(self.actors).cpu()

    def target_flat(self) -> torch.Tensor:
        """The actors' mean, for the record (target.pt): MADDPG has no one network."""
        return self.actors.mean_flat().detach().cpu()

    def state_dict(self) -> dict[str, Any]:
        nets = {"ensemble": self.actors, "critics": self.critics,
                "target_actors": self.target_actors, "target_critics": self.target_critics}
        return {**{name: net.state_dict() for name, net in nets.items()},
                "actor_opt": copy.deepcopy(self.actor_opt.state_dict()),
                "critic_opt": copy.deepcopy(self.critic_opt.state_dict()),
                "noise": self.noise.get_state(),
                "target_version": self.target_version, "n_updates": self.n_updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actors.load_state_dict(state["ensemble"])
        self.critics.load_state_dict(state["critics"])
        self.target_actors.load_state_dict(state["target_actors"])
        self.target_critics.load_state_dict(state["target_critics"])
        self.actor_opt.load_state_dict(copy.deepcopy(state["actor_opt"]))
        self.critic_opt.load_state_dict(copy.deepcopy(state["critic_opt"]))
        self.noise.set_state(state["noise"])
        self.target_version = int(state["target_version"])
        self.n_updates = int(state["n_updates"])
