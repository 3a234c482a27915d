"""Double-DQN learning for a SlotEnsemble: one shared target θ⁻, independent Adam per slot."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from mapf.learn.ensemble import Device, SlotEnsemble, q_forward, stacked_forward
from mapf.learn.inputs import input_tensor
from mapf.learn.mlp_grad import huber_dqn_grads
from mapf.learn.replay import TransitionBatch


def double_dqn_target(
    rewards: torch.Tensor,
    dones: torch.Tensor,
    q_next_online: torch.Tensor,
    q_next_target: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """y = r + γ·(1−done)·Q(s′, argmaxₐ Q(s′,a;θᵢ); θ⁻); Q arrays are (..., A), r/done (...)."""
    a_star = q_next_online.argmax(dim=-1, keepdim=True)
    q_eval = q_next_target.gather(-1, a_star).squeeze(-1)
    not_done = 1.0 - dones.to(q_eval.dtype)
    return rewards.to(q_eval.dtype) + gamma * not_done * q_eval


@dataclass
class SlotBatch:
    """One sampled batch per slot: inputs (S, B, D), actions/rewards/dones (S, B)."""

    obs: torch.Tensor  # float32 (S, B, D)
    actions: torch.Tensor  # int64 (S, B)
    rewards: torch.Tensor  # float32 (S, B)
    next_obs: torch.Tensor  # float32 (S, B, D)
    dones: torch.Tensor  # bool or float (S, B)

    @staticmethod
    def from_transitions(batch: TransitionBatch, n_slots: int, device: Device = "cpu") -> SlotBatch:
        """Split S·B transitions slot-major (rows s·B … s·B+B−1 go to slot s) into net inputs."""
        n = len(batch)
        if n_slots < 1 or n % n_slots:
            raise ValueError(f"{n} transitions do not split evenly into {n_slots} slots")
        b = n // n_slots

        def t(a: np.ndarray | torch.Tensor, *shape: int) -> torch.Tensor:
            a = a if isinstance(a, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(a))
            return a.reshape(n_slots, b, *shape).to(device)

        x = input_tensor(batch.spatial, batch.features)
        nx = input_tensor(batch.next_spatial, batch.next_features)
        return SlotBatch(
            obs=t(x, x.shape[1]),
            actions=t(batch.actions.astype(np.int64, copy=False)),
            rewards=t(batch.rewards.astype(np.float32, copy=False)),
            next_obs=t(nx, nx.shape[1]),
            dones=t(batch.dones.astype(np.bool_, copy=False)),
        )


class SlotLearner:
    """Trains every slot of `ensemble` on its own batch with double DQN against one θ⁻.

    A single Adam over the stacked tensors is an independent Adam per slot because Adam is
    elementwise and each slot's loss only reaches its own slice. (Its step count is shared,
    so this holds exactly as long as every update trains every slot, as `update` does.)
    With `own_targets` each slot bootstraps from its own copy of itself instead (independent
    learners, DQN's periodically copied target: `copy_targets`).
    """

    def __init__(
        self,
        ensemble: SlotEnsemble,
        lr: float,
        gamma: float,
        chunk_slots: int = 64,
        grad_clip: float | None = 10.0,
        huber_delta: float = 1.0,
        own_targets: bool = False,
    ) -> None:
        if chunk_slots < 1:
            raise ValueError(f"chunk_slots must be >= 1, got {chunk_slots}")
        if grad_clip is not None and grad_clip <= 0:
            raise ValueError(f"grad_clip must be > 0 or None, got {grad_clip}")
        self.ensemble = ensemble
        self.gamma = float(gamma)
        self.chunk_slots = int(chunk_slots)
        self.grad_clip = grad_clip
        self.huber_delta = float(huber_delta)
        # Fused Adam is one pass over p, g, m, v instead of ~8 foreach passes: the optimizer step
        # was ~40 % of an update on CPU (the stacked slots make it a big elementwise op).
        fused = ensemble.device.type in ("cpu", "cuda")
        self.optimizer = torch.optim.Adam(ensemble.parameters(), lr=lr, fused=fused)
        # Slots share their start, so their mean is that start: a sound θ⁻ before round 0.
        self.target_flat: torch.Tensor = ensemble.mean_flat().clone()
        # Own targets: a stacked copy of every slot's layers (weights, then biases).
        self.own_targets: list[torch.Tensor] | None = None
        if own_targets:
            layers = (*ensemble.weights(), *ensemble.biases())
            self.own_targets = [p.detach().clone() for p in layers]
        self.n_updates = 0

    @torch.no_grad()
    def copy_targets(self) -> None:
        """Own targets := the slots as they are now (and θ⁻ := their mean, for the record)."""
        if self.own_targets is None:
            raise RuntimeError("copy_targets needs a learner built with own_targets=True")
        for t, p in zip(self.own_targets, (*self.ensemble.weights(), *self.ensemble.biases()),
                        strict=True):
            t.copy_(p)
        self.target_flat = self.ensemble.mean_flat().clone()

    def _next_target_q(self, next_obs: torch.Tensor, c0: int, c1: int) -> torch.Tensor:
        """Q(s′, ·) under the target of slots [c0, c1): θ⁻, or each slot's own copy."""
        if self.own_targets is not None:
            n_w = len(self.own_targets) // 2
            ws = [t[c0:c1] for t in self.own_targets[:n_w]]
            return stacked_forward(ws, [t[c0:c1] for t in self.own_targets[n_w:]], next_obs)
        s, b, d = next_obs.shape
        q = q_forward(self.target_flat, self.ensemble.spec, next_obs.reshape(-1, d))
        return q.view(s, b, -1)

    def set_target(self, flat: torch.Tensor) -> None:
        """θ⁻ := flat (copied onto the ensemble's device)."""
        if flat.shape != self.target_flat.shape:
            want = tuple(self.target_flat.shape)
            raise ValueError(f"target must be {want}, got {tuple(flat.shape)}")
        self.target_flat = flat.detach().to(self.ensemble.device, self.target_flat.dtype).clone()

    @torch.no_grad()  # gradients are written out (mapf.learn.mlp_grad), not taped
    def update(self, batch: SlotBatch) -> dict[str, float]:
        """One gradient step for every slot, each on its own batch row batch.*[slot].

        Returns loss (mean over slots of the per-slot mean Huber loss), q_mean (mean Q(s,a)),
        td_abs_mean (mean |y − Q(s,a)|) and grad_norm (mean per-slot norm before clipping).
        """
        ens = self.ensemble
        s, dev = ens.n_slots, ens.device
        obs, next_obs = batch.obs.to(dev), batch.next_obs.to(dev)
        actions, rewards = batch.actions.to(dev), batch.rewards.to(dev)
        dones = batch.dones.to(dev)
        if obs.ndim != 3 or obs.shape[0] != s or next_obs.shape != obs.shape:
            raise ValueError(f"obs/next_obs must be ({s}, B, D), got {tuple(obs.shape)}")
        b = obs.shape[1]
        for name, a in (("actions", actions), ("rewards", rewards), ("dones", dones)):
            if a.shape != (s, b):
                raise ValueError(f"{name} must be ({s}, {b}), got {tuple(a.shape)}")

        weights, biases = ens.weights(), ens.biases()
        grad_w, grad_b = self._grad_buffers()
        # Stats stay tensors until the end: float() per chunk would sync a GPU 3× per chunk.
        loss_sum = torch.zeros((), device=dev)
        q_sum = torch.zeros((), device=dev)
        td_sum = torch.zeros((), device=dev)
        # Chunks bound activation memory (700 slots at once needed 12.6 GB); each writes its
        # own slots' rows of the gradients.
        for c0 in range(0, s, self.chunk_slots):
            c1 = min(s, c0 + self.chunk_slots)
            q_next_online = ens.forward_slots(next_obs[c0:c1], c0, c1)
            q_next_target = self._next_target_q(next_obs[c0:c1], c0, c1)
            y = double_dqn_target(
                rewards[c0:c1], dones[c0:c1], q_next_online, q_next_target, self.gamma
            )
            loss, q_sa = huber_dqn_grads(
                [w[c0:c1] for w in weights], [bias[c0:c1] for bias in biases], obs[c0:c1],
                actions[c0:c1], y, self.huber_delta,
                [g[c0:c1] for g in grad_w], [g[c0:c1] for g in grad_b],
            )
            loss_sum += loss
            q_sum += q_sa.sum()
            td_sum += (y - q_sa).abs().sum()

        grad_norm = self._clip_per_slot()
        self.optimizer.step()
        self.n_updates += 1
        return {
            "loss": float(loss_sum) / s,
            "q_mean": float(q_sum) / (s * b),
            "td_abs_mean": float(td_sum) / (s * b),
            "grad_norm": grad_norm,
        }

    def _grad_buffers(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The parameters' .grad tensors, made once and overwritten by every update."""
        for p in self.ensemble.parameters():
            if p.grad is None or p.grad.shape != p.shape:
                p.grad = torch.zeros_like(p)
        weights, biases = self.ensemble.weights(), self.ensemble.biases()
        return [w.grad for w in weights], [b.grad for b in biases]  # type: ignore[misc]

    @torch.no_grad()
    def _clip_per_slot(self) -> float:
        """Scale each slot's grad to norm ≤ grad_clip (a global norm would couple slots)."""
        grads = [p.grad for p in self.ensemble.parameters() if p.grad is not None]
        # Each layer's per-slot norms, then the norm across layers: 8 ops for any depth.
        norms = torch.linalg.vector_norm(
            torch.stack([torch.linalg.vector_norm(g.flatten(1), dim=1) for g in grads]), dim=0
        )
        if self.grad_clip is not None:
            # Same rule as clip_grad_norm_: coef = clip / (norm + 1e-6), capped at 1.
            coef = (self.grad_clip / (norms + 1e-6)).clamp(max=1.0)
            if bool((coef < 1.0).any()):  # skip a full pass over the grads when none clip
                for g in grads:
                    g.mul_(coef.view(-1, *([1] * (g.ndim - 1))))
        return float(norms.mean())

    def state_dict(self) -> dict[str, Any]:
        """Optimizer state, θ⁻ and the update count (the ensemble checkpoints itself)."""
        return {
            # Deep copy: Adam's state_dict hands out its live m/v tensors, and a learner loaded
            # from it would share them, each update moving the other's state.
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "target_flat": self.target_flat.detach().cpu().clone(),
            "n_updates": self.n_updates,
            **({} if self.own_targets is None else
               {"own_targets": [t.detach().cpu().clone() for t in self.own_targets]}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned (copied, so `state` stays independent)."""
        self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        self.set_target(state["target_flat"])
        self.n_updates = int(state["n_updates"])
        if self.own_targets is not None:
            for t, saved in zip(self.own_targets, state["own_targets"], strict=True):
                t.copy_(saved)
