"""The narrow-output layers: the same values and gradients as the plain batched products."""

from __future__ import annotations

import pytest
import torch

from mapf.bench.learner import _right_operand, per_slot_runner
from mapf.learn.narrow import NARROW, is_narrow, linear, stacked_linear


def _plain_grads(
    h: torch.Tensor, w: torch.Tensor, b: torch.Tensor, g: torch.Tensor
) -> tuple[torch.Tensor | None, ...]:
    hp, wp, bp = (t.detach().clone().requires_grad_() for t in (h, w, b))
    out = torch.baddbmm(bp, hp, wp)
    out.backward(g)
    return out.detach(), hp.grad, wp.grad, bp.grad


@pytest.mark.parametrize("n_out", [1, 5, NARROW - 1, NARROW, 40])
def test_stacked_linear_matches_baddbmm(n_out: int) -> None:
    gen = torch.Generator().manual_seed(n_out)
    h = torch.randn(3, 7, 20, generator=gen)
    w = torch.randn(3, 20, n_out, generator=gen)
    b = torch.randn(3, 1, n_out, generator=gen)
    g = torch.randn(3, 7, n_out, generator=gen)
    want, want_h, want_w, want_b = _plain_grads(h, w, b, g)
    hp, wp, bp = (t.clone().requires_grad_() for t in (h, w, b))
    got = stacked_linear(hp, wp, bp)
    got.backward(g)
    torch.testing.assert_close(got.detach(), want)
    for mine, theirs in ((hp.grad, want_h), (wp.grad, want_w), (bp.grad, want_b)):
        assert mine is not None and theirs is not None
        assert mine.shape == theirs.shape and mine.is_contiguous()
        torch.testing.assert_close(mine, theirs)
    with torch.no_grad():
        torch.testing.assert_close(stacked_linear(h, w, b), want)


def test_stacked_linear_bias_may_broadcast() -> None:
    h = torch.randn(2, 3, 4)
    w = torch.randn(2, 4, 5, requires_grad=True)
    b = torch.randn(5, requires_grad=True)  # one bias for every slot
    stacked_linear(h, w, b).sum().backward()
    assert b.grad is not None
    torch.testing.assert_close(b.grad, torch.full((5,), 6.0))


def test_stacked_linear_gradcheck_in_double() -> None:
    h = torch.randn(2, 4, 6, dtype=torch.float64, requires_grad=True)
    w = torch.randn(2, 6, 5, dtype=torch.float64, requires_grad=True)
    b = torch.randn(2, 1, 5, dtype=torch.float64, requires_grad=True)
    assert is_narrow(w)
    assert torch.autograd.gradcheck(stacked_linear, (h, w, b))


def test_linear_matches_addmm_with_grads() -> None:
    h = torch.randn(9, 12, requires_grad=True)
    flat = torch.randn(12 * 5 + 5, requires_grad=True)
    w, b = flat[:60].view(12, 5), flat[60:]
    got = linear(h, w, b)
    torch.testing.assert_close(got, torch.addmm(b, h, w))
    got.sum().backward()
    assert flat.grad is not None and h.grad is not None
    torch.testing.assert_close(flat.grad[60:], torch.full((5,), 9.0))
    torch.testing.assert_close(flat.grad[:60].view(12, 5), h.detach().sum(0, keepdim=True).t()
                               .expand(12, 5))


def test_bench_peak_runs_narrow_products_transposed() -> None:
    assert _right_operand(128, 5).shape == (128, 5) and _right_operand(128, 5).stride() == (1, 128)
    assert _right_operand(128, NARROW).is_contiguous()
    assert _right_operand(64, 5, batch=3).stride() == (320, 1, 64)
    per_slot_runner([(3, 64, 32, 5, True), (3, 32, 64, 5, False), (1, 96, 64, 5, False)])()
