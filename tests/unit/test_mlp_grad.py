"""The written-out double-DQN gradient against autograd's, and torch's input conversion."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mapf.learn.ensemble import NetSpec, SlotEnsemble, stacked_forward
from mapf.learn.inputs import input_tensor, to_input
from mapf.learn.mlp_grad import huber_dqn_grads


def autograd_reference(
    ens: SlotEnsemble, x: torch.Tensor, actions: torch.Tensor, y: torch.Tensor, delta: float
) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """The loss and its gradients as the taped update computed them."""
    ws, bs = ens.weights(), ens.biases()
    q = stacked_forward(ws, bs, x)
    q_sa = q.gather(2, actions.unsqueeze(2)).squeeze(2)
    loss = F.huber_loss(q_sa, y, reduction="none", delta=delta).mean(1).sum()
    return loss.detach(), list(torch.autograd.grad(loss, [*ws, *bs]))


# Hidden widths both under and over the narrow cut (16): every branch of the backward.
@pytest.mark.parametrize(("obs_dim", "hidden", "slots", "rows"),
                         [(30, (20, 7), 3, 11), (12, (32,), 2, 9), (9, (), 4, 6)])
@pytest.mark.parametrize("delta", [1.0, 0.05])
def test_grads_match_autograd(
    obs_dim: int, hidden: tuple[int, ...], slots: int, rows: int, delta: float
) -> None:
    torch.manual_seed(0)
    ens = SlotEnsemble(NetSpec(obs_dim, 5, hidden), slots, seed=1, common_init=False).double()
    x = torch.rand(slots, rows, obs_dim, dtype=torch.float64)
    actions = torch.randint(0, 5, (slots, rows))
    y = 3 * torch.randn(slots, rows, dtype=torch.float64)  # many |q − y| beyond δ
    loss_ref, grads_ref = autograd_reference(ens, x, actions, y, delta)
    # Buffers start as NaN: every element must be written, none accumulated.
    gw = [torch.full_like(w, float("nan")) for w in ens.weights()]
    gb = [torch.full_like(b, float("nan")) for b in ens.biases()]
    loss, q_sa = huber_dqn_grads(ens.weights(), ens.biases(), x, actions, y, delta, gw, gb)
    torch.testing.assert_close(loss, loss_ref)
    for got, want in zip([*gw, *gb], grads_ref, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-12)
    assert any(float(g.abs().max()) > 0 for g in gw)
    q = stacked_forward(ens.weights(), ens.biases(), x).detach()
    torch.testing.assert_close(q_sa, q.gather(2, actions.unsqueeze(2)).squeeze(2))


def test_grads_leave_the_parameters_untouched() -> None:
    ens = SlotEnsemble(NetSpec(10, 5, (8,)), 2, seed=0)
    before = [p.detach().clone() for p in ens.parameters()]
    gw = [torch.empty_like(w) for w in ens.weights()]
    gb = [torch.empty_like(b) for b in ens.biases()]
    x = torch.rand(2, 4, 10)
    huber_dqn_grads(ens.weights(), ens.biases(), x, torch.zeros(2, 4, dtype=torch.long),
                    torch.ones(2, 4), 1.0, gw, gb)
    for p, b in zip(ens.parameters(), before, strict=True):
        assert torch.equal(p.detach(), b)


@pytest.mark.parametrize("dtype", [np.bool_, np.uint8, np.float32])
def test_input_tensor_equals_to_input(dtype: type) -> None:
    rng = np.random.default_rng(0)
    spatial: np.ndarray = (rng.random((7, 2, 3, 5, 5)) < 0.3).astype(dtype)
    features = rng.random((7, 4), dtype=np.float32)
    got = input_tensor(spatial, features)
    assert got.dtype == torch.float32
    np.testing.assert_array_equal(got.numpy(), to_input(spatial, features))


def test_input_tensor_rejects_mismatched_rows() -> None:
    with pytest.raises(ValueError, match="features must be"):
        input_tensor(np.zeros((3, 4), np.bool_), np.zeros((2, 1), np.float32))
