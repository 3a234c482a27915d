"""The double-DQN loss gradient of stacked ReLU MLPs, written out: one forward, one backward.

The network is a fixed stack of linear layers and ReLUs, so its backward is a few products
and a mask per layer. Written out, it needs no tape: no graph to build, no node per op, no
fresh gradient tensors (every gradient lands in a preallocated buffer). On two CPU cores
that took ~0.2 ms of fixed cost off an update and ~0.5 ms off a 128-row `small` one, with
the same products in the same order, so the same numbers bit for bit (docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from mapf.learn.ensemble import stacked_activations
from mapf.learn.narrow import is_narrow


@torch.no_grad()
def huber_dqn_grads(
    weights: Sequence[torch.Tensor],
    biases: Sequence[torch.Tensor],
    obs: torch.Tensor,
    actions: torch.Tensor,
    targets: torch.Tensor,
    delta: float,
    grad_weights: Sequence[torch.Tensor],
    grad_biases: Sequence[torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Gradients of Σ_slots mean_B Huber(Q(s, a), y) into grad_weights/grad_biases (overwritten).

    obs (S, B, D), actions and targets (S, B); grad buffers shaped as their parameters. Returns
    the loss (the sum over slots) and Q(s, a) (S, B), both detached.
    """
    acts = stacked_activations(weights, biases, obs)
    q = acts[-1]
    index = actions.unsqueeze(2)
    q_sa = q.gather(2, index).squeeze(2)
    diff = q_sa - targets
    loss = torch.nn.functional.huber_loss(q_sa, targets, reduction="sum", delta=delta)
    loss = loss / q_sa.shape[1]
    # d Huber / dq = clamp(q − y, ±δ); the mean over B divides by B.
    grad = torch.zeros_like(q).scatter_(2, index, diff.clamp_(-delta, delta).unsqueeze_(2))
    grad.div_(q_sa.shape[1])
    for k in range(len(weights) - 1, -1, -1):
        w, h_in = weights[k], acts[k]
        if is_narrow(w):  # (gᵀ·h)ᵀ: the narrow product in its fast orientation
            grad_weights[k].copy_(torch.bmm(grad.transpose(1, 2), h_in).transpose(1, 2))
        else:
            torch.bmm(h_in.transpose(1, 2), grad, out=grad_weights[k])
        torch.sum(grad, dim=1, keepdim=True, out=grad_biases[k])
        if k:
            wt = w.transpose(1, 2)
            grad = torch.bmm(grad, wt.contiguous() if is_narrow(w) else wt)
            # ReLU's backward from its output: h > 0 exactly where its input was.
            grad = torch.ops.aten.threshold_backward(grad, acts[k], 0)
    return loss, q_sa
