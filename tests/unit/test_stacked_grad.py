"""The hand-written backward of the stacked MLP and the update built on it, against autograd."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mapf.learn.dqn import SlotBatch, SlotLearner, double_dqn_target
from mapf.learn.ensemble import NetSpec, SlotEnsemble, init_flat, q_forward, stacked_forward
from mapf.learn.inputs import to_input
from mapf.learn.replay import TransitionBatch
from mapf.learn.stacked_grad import backward_into, forward_keep, huber_grad


def stacked_layers(s: int, dims: list[int], seed: int) -> tuple[list[torch.Tensor], ...]:
    g = torch.Generator().manual_seed(seed)
    pairs = zip(dims[:-1], dims[1:], strict=True)
    ws = [torch.randn(s, i, o, generator=g) / i**0.5 for i, o in pairs]
    bs = [torch.randn(s, 1, o, generator=g) for o in dims[1:]]
    return ws, bs


@pytest.mark.parametrize("dims", [[7, 3], [7, 6, 3], [9, 8, 8, 4]])
def test_backward_into_matches_autograd_on_the_first_rows(dims: list[int]) -> None:
    s, rows, extra = 3, 5, 4
    ws, bs = stacked_layers(s, dims, seed=len(dims))
    x = torch.randn(s, rows + extra, dims[0], generator=torch.Generator().manual_seed(1))
    grad_q = torch.randn(s, rows, dims[-1], generator=torch.Generator().manual_seed(2))

    leaves = [t.clone().requires_grad_() for t in (*ws, *bs)]
    q = stacked_forward(leaves[: len(ws)], leaves[len(ws):], x[:, :rows])
    want = torch.autograd.grad((q * grad_q).sum(), leaves)  # d/dθ of <grad_q, q>

    acts = forward_keep(ws, bs, x)  # over every row: the extra ones must not count
    torch.testing.assert_close(acts[-1][:, :rows], q.detach())
    gw = [torch.full_like(w, float("nan")) for w in ws]  # every entry must be written
    gb = [torch.full_like(b, float("nan")) for b in bs]
    backward_into(ws, acts, grad_q, gw, gb)
    for got, ref in zip([*gw, *gb], want, strict=True):
        torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-6)


def test_huber_grad_is_the_derivative_of_torchs_huber_loss() -> None:
    diff = torch.tensor([-3.0, -1.0, -0.25, 0.0, 0.5, 2.0], requires_grad=True)
    (g,) = torch.autograd.grad(F.huber_loss(diff, torch.zeros(6), reduction="sum", delta=1.0),
                               diff)
    torch.testing.assert_close(huber_grad(diff.detach(), 1.0), g)


def autograd_update_grads(ens: SlotEnsemble, target: torch.Tensor, batch: SlotBatch,
                          gamma: float, delta: float) -> list[torch.Tensor]:
    """The update's gradients the plain way: autograd through the per-slot mean Huber loss."""
    params = [*ens.weights(), *ens.biases()]
    leaves = [p.detach().clone().requires_grad_() for p in params]
    n = len(ens.weights())
    s, b, d = batch.obs.shape
    with torch.no_grad():
        q_next = stacked_forward(leaves[:n], leaves[n:], batch.next_obs)
        q_tgt = q_forward(target, ens.spec, batch.next_obs.reshape(-1, d)).view(s, b, -1)
        y = double_dqn_target(batch.rewards, batch.dones, q_next, q_tgt, gamma)
    q = stacked_forward(leaves[:n], leaves[n:], batch.obs)
    q_sa = q.gather(2, batch.actions.unsqueeze(2)).squeeze(2)
    loss = F.huber_loss(q_sa, y, reduction="none", delta=delta).mean(1).sum()
    return list(torch.autograd.grad(loss, leaves))


@pytest.mark.parametrize("chunk", [4, 3, 1])
def test_the_update_writes_autograds_gradients(chunk: int) -> None:
    spec = NetSpec(obs_dim=12, n_actions=5, hidden=(10, 6))
    s, b = 4, 8
    rng = np.random.default_rng(0)
    n = s * b
    batch = SlotBatch.from_transitions(TransitionBatch(
        spatial=rng.random((n, 2, 5)) < 0.3, features=rng.random((n, 2), dtype=np.float32),
        actions=rng.integers(0, 5, n), rewards=rng.normal(size=n).astype(np.float32) * 3,
        next_spatial=rng.random((n, 2, 5)) < 0.3,
        next_features=rng.random((n, 2), dtype=np.float32), dones=rng.random(n) < 0.3,
    ), s)
    assert batch.joint is not None and batch.joint.shape == (s, 2 * b, 12)
    ens = SlotEnsemble(spec, s, seed=0)
    for i in range(s):
        ens.set_slot_flat(i, init_flat(spec, 30 + i))
    learner = SlotLearner(ens, lr=1e-3, gamma=0.9, chunk_slots=chunk, grad_clip=None,
                          huber_delta=0.5)
    learner.set_target(init_flat(spec, 99))
    want = autograd_update_grads(ens, learner.target_flat, batch, 0.9, 0.5)
    learner.update(batch)
    got = [p.grad for p in (*ens.weights(), *ens.biases())]
    for g, ref in zip(got, want, strict=True):
        assert g is not None
        torch.testing.assert_close(g, ref, rtol=1e-4, atol=1e-6)
    assert max(float(r.abs().max()) for r in want) > 1e-3  # a real gradient was compared


def test_to_input_fills_a_strided_view_as_it_returns_rows() -> None:
    rng = np.random.default_rng(3)
    spatial, feats = rng.random((6, 2, 3)) < 0.5, rng.random((6, 4), dtype=np.float32)
    joint = np.full((3, 2, 2, 10), np.nan, dtype=np.float32)  # (slots, s|s′, rows, D)
    to_input(spatial, feats, out=joint[:, 1])
    np.testing.assert_array_equal(joint[:, 1].reshape(6, 10), to_input(spatial, feats))
    assert np.isnan(joint[:, 0]).all()
    with pytest.raises(ValueError, match="out must be"):
        to_input(spatial, feats, out=np.empty((5, 10), np.float32))
