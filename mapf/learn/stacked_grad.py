"""The stacked MLP's backward pass by hand: activations kept from one forward, grads in place.

Autograd records a graph, allocates a gradient per parameter and, for a forward it cannot
share, runs the online net twice (on s with grad, on s′ without). Written out, the update
runs one forward over s and s′ together (twice the rows per GEMM: small-M GEMMs run well
below the peak) and writes every gradient straight into preallocated tensors. The
equivalence with autograd is a unit test (tests/unit/test_stacked_grad.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


@torch.no_grad()
def forward_keep(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor
) -> list[torch.Tensor]:
    """[x, h₁, …, q] through stacked layers w (S, in, out), b (S, 1, out), ReLU between."""
    acts = [x]
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        h = torch.baddbmm(b, acts[-1], w)
        acts.append(torch.relu_(h) if k < len(weights) - 1 else h)
    return acts


@torch.no_grad()
def backward_into(
    weights: Sequence[torch.Tensor],
    acts: Sequence[torch.Tensor],
    grad_q: torch.Tensor,
    grad_weights: Sequence[torch.Tensor],
    grad_biases: Sequence[torch.Tensor],
) -> None:
    """Write d loss / d (w, b) of every layer into grad_weights/grad_biases (same shapes).

    `grad_q` (S, R, A) is d loss / d q for the first R rows of the forward `acts` came from;
    the other rows (s′ in the fused update) take no part. ReLU's derivative is read off its
    output (h > 0 where z > 0), so the pre-activations need not be kept.
    """
    rows = grad_q.shape[1]
    dz = grad_q
    for k in range(len(weights) - 1, -1, -1):
        h_in = acts[k][:, :rows]
        torch.bmm(h_in.transpose(1, 2), dz, out=grad_weights[k])
        torch.sum(dz, dim=1, keepdim=True, out=grad_biases[k])
        if k:
            dh = torch.bmm(dz, weights[k].transpose(1, 2))
            dz = dh.mul_(h_in > 0)


def huber_grad(diff: torch.Tensor, delta: float) -> torch.Tensor:
    """d/d diff of huber(diff, δ): diff where |diff| ≤ δ, else ±δ."""
    return diff.clamp(-delta, delta)

