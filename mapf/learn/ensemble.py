"""Stacked per-slot Q-networks: S ReLU MLPs held as (S, in, out) tensors, run as batched bmm."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from mapf.learn.convnet import ConvSpec, conv_head, init_conv
from mapf.learn.narrow import linear, stacked_linear

Device = str | torch.device


@dataclass(frozen=True)
class NetSpec:
    """Shape of one Q-network: obs_dim -> hidden... -> n_actions, ReLU between layers; with
    `conv`, a 3×3 convolution over the view comes first (the centralised baseline's net)."""

    obs_dim: int
    n_actions: int
    hidden: tuple[int, ...] = (256, 256)
    conv: ConvSpec | None = None

    @property
    def layer_dims(self) -> list[tuple[int, int]]:
        """(in, out) per linear layer."""
        first = self.obs_dim
        if self.conv is not None:
            first += self.conv.out_size - self.conv.in_size
        dims = [first, *self.hidden, self.n_actions]
        return list(zip(dims[:-1], dims[1:], strict=True))

    @property
    def conv_params(self) -> int:
        """Length of the convolution's part, which leads the flat vector (0 without one)."""
        return self.conv.n_params if self.conv is not None else 0

    @property
    def n_params(self) -> int:
        """Length P of the flat parameter vector."""
        return self.conv_params + sum(i * o + o for i, o in self.layer_dims)


def flat_layout(spec: NetSpec) -> list[tuple[int, int, int]]:
    """Per layer: (offset of W, in, out); W is stored (in, out) row-major, b (out,) follows
    (after the convolution's parameters, if any)."""
    out: list[tuple[int, int, int]] = []
    off = spec.conv_params
    for i, o in spec.layer_dims:
        out.append((off, i, o))
        off += i * o + o
    return out


def init_flat(spec: NetSpec, seed: int, device: Device = "cpu") -> torch.Tensor:
    """(P,) float32 parameters of one net: W, b ~ U(-1/√in, 1/√in) as nn.Linear's default init.

    Drawn on the CPU from a private generator so the result depends on `seed` only, not on the
    device or the global torch RNG.
    """
    gen = torch.Generator(device="cpu").manual_seed(int(seed))
    parts: list[torch.Tensor] = [] if spec.conv is None else [init_conv(spec.conv, gen)]
    for i, o in spec.layer_dims:
        bound = 1.0 / math.sqrt(i)
        parts.append(torch.empty(i * o).uniform_(-bound, bound, generator=gen))
        parts.append(torch.empty(o).uniform_(-bound, bound, generator=gen))
    return torch.cat(parts).to(device)


def q_forward(flat: torch.Tensor, spec: NetSpec, x: torch.Tensor) -> torch.Tensor:
    """Q-values (B, A) of the net whose flat parameters are `flat`, for inputs x (B, D)."""
    if flat.shape != (spec.n_params,):
        raise ValueError(f"flat must be ({spec.n_params},), got {tuple(flat.shape)}")
    h = x if spec.conv is None else conv_head(flat[: spec.conv_params], spec.conv, x)
    layout = flat_layout(spec)
    for k, (off, i, o) in enumerate(layout):
        w = flat[off : off + i * o].view(i, o)  # views into flat: no parameter copies
        b = flat[off + i * o : off + i * o + o]
        h = linear(h, w, b)
        if k < len(layout) - 1:
            h = torch.relu(h)
    return h


def group_ranks(groups: np.ndarray, n_groups: int) -> tuple[np.ndarray, int]:
    """Each item's place within its group (stable order), and the largest group's size.

    `groups` holds ints in [0, n_groups); items j with groups[j] == g get ranks 0, 1, … in
    the order they appear.
    """
    counts = np.bincount(groups, minlength=n_groups)
    order = np.argsort(groups, kind="stable")
    starts = np.cumsum(counts) - counts
    rank = np.empty_like(groups)
    rank[order] = np.arange(groups.shape[0]) - starts[groups[order]]
    return rank, int(counts.max())


def stacked_activations(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor
) -> list[torch.Tensor]:
    """Every layer's input and the output, [x, h₁, …, Q], for x (S, B, D) through stacked
    layers w (S, in, out), b (S, 1, out), ReLU between (the backward of mapf.learn.mlp_grad
    needs them all)."""
    acts = [x]
    last = len(weights) - 1
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        h = stacked_linear(acts[-1], w, b)
        # In place on the product's fresh output; ReLU's backward reads only its result.
        acts.append(h if k == last else h.relu_())
    return acts


def stacked_forward(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor
) -> torch.Tensor:
    """(S, B, D) -> (S, B, A) through stacked layers w (S, in, out), b (S, 1, out), ReLU between."""
    return stacked_activations(weights, biases, x)[-1]


class SlotEnsemble(nn.Module):
    """S slot networks as stacked parameters w{l} (S, in, out) and b{l} (S, 1, out)."""

    def __init__(
        self, spec: NetSpec, n_slots: int, seed: int, device: Device = "cpu",
        common_init: bool = True,
    ) -> None:
        super().__init__()
        if n_slots < 1:
            raise ValueError(f"n_slots must be >= 1, got {n_slots}")
        if spec.conv is not None:
            raise ValueError("slot ensembles are MLPs: a conv net is the centralised baseline's")
        self.spec = spec
        self.n_slots = int(n_slots)
        self._n_layers = len(spec.layer_dims)
        for k, (i, o) in enumerate(spec.layer_dims):
            self.register_parameter(
                f"w{k}", nn.Parameter(torch.empty(n_slots, i, o, device=device))
            )
            self.register_parameter(
                f"b{k}", nn.Parameter(torch.empty(n_slots, 1, o, device=device))
            )
        # Common start for every slot (DESIGN §4): averaging only makes sense from one init.
        self.load_flat_all(init_flat(spec, seed, device))
        if not common_init:  # the ablation: slot i starts from seed + i
            for i in range(1, n_slots):
                self.set_slot_flat(i, init_flat(spec, seed + i, device))

    @property
    def device(self) -> torch.device:
        """Device the parameters live on."""
        return self.weights()[0].device

    def weights(self) -> list[nn.Parameter]:
        """Stacked weights, one (S, in, out) per layer."""
        # _parameters directly: get_parameter parses a dotted path, ~2 µs a call, and the
        # acting and training paths ask for these several times per step.
        return [self._parameters[f"w{k}"] for k in range(self._n_layers)]  # type: ignore[misc]

    def biases(self) -> list[nn.Parameter]:
        """Stacked biases, one (S, 1, out) per layer."""
        return [self._parameters[f"b{k}"] for k in range(self._n_layers)]  # type: ignore[misc]

    def forward_slots(self, x: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """(stop-start, B, D) -> (stop-start, B, A) through slots [start, stop) (param views)."""
        if x.ndim != 3 or x.shape[0] != stop - start:
            raise ValueError(f"x must be ({stop - start}, B, D), got {tuple(x.shape)}")
        if start == 0 and stop == self.n_slots:
            # The parameters themselves: backward() through a slice would allocate and
            # zero-fill a full-size gradient per layer before copying into it.
            return stacked_forward(self.weights(), self.biases(), x)
        ws = [w[start:stop] for w in self.weights()]
        return stacked_forward(ws, [b[start:stop] for b in self.biases()], x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Q-values (S, B, A) for x (S, B, D): slot s's net applied to x[s]."""
        return self.forward_slots(x, 0, self.n_slots)

    @torch.no_grad()
    def act_values(self, slots: torch.Tensor | np.ndarray, x: torch.Tensor) -> torch.Tensor:
        """Q-values (N, A) of body j under slot slots[j]'s net, for x (N, D); no autograd.

        The result lives on the ensemble's device (x is moved there).

        Bodies are grouped by slot into one zero-padded (S', Bmax, D) tensor and run as one
        baddbmm per layer; weights are never gathered per body (that would cost N×P memory).
        Only the slot range [min, max] that is used runs, as parameter views: round-robin maps
        with fewer bodies than slots use a prefix. The grouping is index arithmetic on N
        small ints, done in numpy: as torch ops it cost twice the forward pass itself.
        """
        x = x.to(self.device)
        ids = np.asarray(slots.cpu() if isinstance(slots, torch.Tensor) else slots)
        ids = ids.astype(np.int64, copy=False).reshape(-1)
        n = ids.shape[0]
        if x.ndim != 2 or x.shape[0] != n:
            raise ValueError(f"x must be (N={n}, D), got {tuple(x.shape)}")
        if n == 0:
            return x.new_zeros((0, self.spec.n_actions))
        lo, hi = int(ids.min()), int(ids.max()) + 1
        if lo < 0 or hi > self.n_slots:
            raise ValueError(f"slot ids must be in [0, {self.n_slots}), got [{lo}, {hi - 1}]")
        rel = ids - lo
        rank, width = group_ranks(rel, hi - lo)
        rel_t = torch.from_numpy(rel).to(x.device)
        rank_t = torch.from_numpy(rank).to(x.device)
        padded = x.new_zeros((hi - lo, width, x.shape[1]))
        padded[rel_t, rank_t] = x
        return self.forward_slots(padded, lo, hi)[rel_t, rank_t]

    @torch.no_grad()
    def sum_flat(self) -> torch.Tensor:
        """(P,) Σθ over all slots, in init_flat's layout."""
        parts: list[torch.Tensor] = []
        for w, b in zip(self.weights(), self.biases(), strict=True):
            parts.append(w.sum(0).reshape(-1))
            parts.append(b.sum(0).reshape(-1))
        return torch.cat(parts)

    def mean_flat(self) -> torch.Tensor:
        """(P,) mean θ over all slots."""
        return self.sum_flat() / self.n_slots

    @torch.no_grad()
    def get_slot_flat(self, i: int) -> torch.Tensor:
        """(P,) copy of slot i's parameters."""
        parts: list[torch.Tensor] = []
        for w, b in zip(self.weights(), self.biases(), strict=True):
            parts.append(w[i].reshape(-1))
            parts.append(b[i].reshape(-1))
        return torch.cat(parts)

    def _check_flat(self, flat: torch.Tensor) -> torch.Tensor:
        if flat.shape != (self.spec.n_params,):
            raise ValueError(f"flat must be ({self.spec.n_params},), got {tuple(flat.shape)}")
        return flat.to(device=self.device, dtype=self.weights()[0].dtype)

    @torch.no_grad()
    def set_slot_flat(self, i: int, flat: torch.Tensor) -> None:
        """Slot i := flat (in place, so optimizer references stay valid)."""
        flat = self._check_flat(flat)
        for (off, n_in, n_out), w, b in zip(
            flat_layout(self.spec), self.weights(), self.biases(), strict=True
        ):
            w[i].copy_(flat[off : off + n_in * n_out].view(n_in, n_out))
            b[i].copy_(flat[off + n_in * n_out : off + n_in * n_out + n_out].view(1, n_out))

    @torch.no_grad()
    def load_flat_all(self, flat: torch.Tensor) -> None:
        """Every slot := flat (in place)."""
        flat = self._check_flat(flat)
        for (off, n_in, n_out), w, b in zip(
            flat_layout(self.spec), self.weights(), self.biases(), strict=True
        ):
            wb = off + n_in * n_out
            w.copy_(flat[off:wb].view(1, n_in, n_out).expand_as(w))
            b.copy_(flat[wb : wb + n_out].view(1, 1, n_out).expand_as(b))

    @torch.no_grad()
    def pull_toward(self, flat: torch.Tensor, fraction: float) -> None:
        """θᵢ ← θᵢ + fraction·(flat − θᵢ) for every slot (1 = FedAvg's reset, 0 = nothing)."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"fraction must lie in [0, 1], got {fraction}")
        if fraction == 0.0:
            return
        flat = self._check_flat(flat)
        for (off, n_in, n_out), w, b in zip(
            flat_layout(self.spec), self.weights(), self.biases(), strict=True
        ):
            wb = off + n_in * n_out
            w.lerp_(flat[off:wb].view(1, n_in, n_out).expand_as(w), fraction)
            b.lerp_(flat[wb : wb + n_out].view(1, 1, n_out).expand_as(b), fraction)
