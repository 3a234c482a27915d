"""Layers with a narrow output (the Q-head's 5 actions) run with their weight transposed.

On CPU, a product whose result has fewer columns than one SIMD register of floats runs 2-7×
slower with its (in, out) weight row-major than with the same weight as an (out, in) matrix
passed transposed: at out = 5, 128 → 5 over 1 024 rows takes ~0.25 ms one way and ~0.08 ms
the other, and its weight gradient, hᵀ·g against (gᵀ·h)ᵀ, 0.25 ms against 0.05
(docs/performance.md). Parameters stay (in, out); only the products change orientation,
through an autograd Function whose backward takes the fast orientation too.
"""

from __future__ import annotations

from typing import Any

import torch

# Narrower than 16 float32 columns (one AVX-512 register) the row-major kernels lose; from 16
# up both orientations measured the same.
NARROW = 16


def is_narrow(w: torch.Tensor) -> bool:
    """Whether a weight (..., in, out) has an output narrow enough to transpose."""
    return w.shape[-1] < NARROW and w.device.type == "cpu"


class _StackedNarrowLinear(torch.autograd.Function):
    """h (S, B, I) · w (S, I, O) + b (S, 1, O), with w's products in (O, I) orientation."""

    @staticmethod
    def forward(ctx: Any, h: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        wt = w.transpose(1, 2).contiguous()  # (S, O, I): O·I floats per slot, a tiny copy
        ctx.save_for_backward(h, wt)
        ctx.bias_shape = b.shape  # the bias may broadcast: its gradient sums back to it
        return torch.baddbmm(b, h, wt.transpose(1, 2))

    @staticmethod
    def backward(ctx: Any, *grads: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        (g,) = grads
        h, wt = ctx.saved_tensors
        need_h, need_w, need_b = ctx.needs_input_grad
        grad_h = torch.bmm(g, wt) if need_h else None
        # (gᵀ·h)ᵀ rather than hᵀ·g: the same numbers, the product in its fast orientation.
        grad_w = torch.bmm(g.transpose(1, 2), h).transpose(1, 2).contiguous() if need_w else None
        grad_b = g.sum_to_size(ctx.bias_shape) if need_b else None
        return grad_h, grad_w, grad_b


def stacked_linear(h: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(S, B, I) -> (S, B, O): h·w + b per slot, narrow outputs in their fast orientation."""
    if not is_narrow(w):
        return torch.baddbmm(b, h, w)
    # Under no_grad too (acting, targets): the Function then records no graph.
    out: torch.Tensor = _StackedNarrowLinear.apply(h, w, b)
    return out


def linear(h: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, I) -> (B, O): h·w + b for one net's (I, O) weight (θ⁻, evaluation, the central net;
    autograd's addmm backward already follows a transposed weight's orientation)."""
    if is_narrow(w):
        w = w.t().contiguous().t()
    return torch.addmm(b, h, w)
