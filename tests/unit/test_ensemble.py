"""Stacked slot networks: common init, batched forward and act_values against plain loops."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from mapf.learn.ensemble import (
    NetSpec,
    SlotEnsemble,
    flat_layout,
    group_ranks,
    init_flat,
    q_forward,
)

SPEC = NetSpec(obs_dim=11, n_actions=5, hidden=(7, 6))


def distinct_ensemble(n_slots: int = 4) -> SlotEnsemble:
    """An ensemble whose slots all differ (as after training)."""
    ens = SlotEnsemble(SPEC, n_slots, seed=0)
    for i in range(n_slots):
        ens.set_slot_flat(i, init_flat(SPEC, 100 + i))
    return ens


def linear_mlp(flat: torch.Tensor, spec: NetSpec) -> nn.Sequential:
    """A plain nn.Linear MLP holding the flat parameters (flat stores W as (in, out))."""
    layers: list[nn.Module] = []
    for k, (off, i, o) in enumerate(flat_layout(spec)):
        lin = nn.Linear(i, o)
        with torch.no_grad():
            lin.weight.copy_(flat[off : off + i * o].view(i, o).T)
            lin.bias.copy_(flat[off + i * o : off + i * o + o])
        layers.append(lin)
        if k < len(spec.layer_dims) - 1:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def test_n_params_counts_weights_and_biases() -> None:
    assert SPEC.n_params == 11 * 7 + 7 + 7 * 6 + 6 + 6 * 5 + 5
    assert init_flat(SPEC, 0).shape == (SPEC.n_params,)


def test_init_deterministic_by_seed_and_differs_across_seeds() -> None:
    a, b, c = init_flat(SPEC, 3), init_flat(SPEC, 3), init_flat(SPEC, 4)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)
    torch.manual_seed(123)  # the global RNG must not matter
    assert torch.equal(init_flat(SPEC, 3), a)


def test_init_bounds_like_linear() -> None:
    flat = init_flat(SPEC, 0)
    for off, i, o in flat_layout(SPEC):
        bound = 1.0 / i**0.5
        chunk = flat[off : off + i * o + o]
        assert chunk.abs().max() <= bound
        assert chunk.abs().max() > 0.5 * bound  # really spread over the range


def test_all_slots_share_the_init() -> None:
    ens = SlotEnsemble(SPEC, 5, seed=9)
    ref = init_flat(SPEC, 9)
    for i in range(5):
        assert torch.equal(ens.get_slot_flat(i), ref)
    assert torch.allclose(ens.mean_flat(), ref)


def test_forward_equals_loop_of_linear_mlps() -> None:
    ens = distinct_ensemble(4)
    x = torch.randn(4, 3, SPEC.obs_dim, generator=torch.Generator().manual_seed(0))
    out = ens(x)
    assert out.shape == (4, 3, SPEC.n_actions)
    for i in range(4):
        flat = ens.get_slot_flat(i)
        ref = linear_mlp(flat, SPEC)(x[i])
        torch.testing.assert_close(out[i], ref, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(q_forward(flat, SPEC, x[i]), ref, rtol=1e-5, atol=1e-6)
    # Slots really differ, so the comparison above can tell slots apart.
    assert not torch.allclose(out[0], out[1])


@pytest.mark.parametrize(
    "slots", [[2, 0, 2, 2, 1, 3, 0], [1, 1, 1], [0, 1], [3], [2, 3, 2]], ids=str
)
def test_act_values_equals_per_body_loop(slots: list[int]) -> None:
    ens = distinct_ensemble(4)
    x = torch.randn(len(slots), SPEC.obs_dim, generator=torch.Generator().manual_seed(1))
    out = ens.act_values(torch.tensor(slots), x)
    assert out.shape == (len(slots), SPEC.n_actions)
    for j, s in enumerate(slots):
        ref = q_forward(ens.get_slot_flat(s), SPEC, x[j : j + 1])[0]
        torch.testing.assert_close(out[j], ref, rtol=1e-5, atol=1e-6)


def test_act_values_edge_cases() -> None:
    ens = distinct_ensemble(3)
    assert ens.act_values(torch.zeros(0, dtype=torch.long), torch.zeros(0, SPEC.obs_dim)).shape == (
        0,
        SPEC.n_actions,
    )
    with pytest.raises(ValueError, match="slot ids"):
        ens.act_values(torch.tensor([0, 3]), torch.zeros(2, SPEC.obs_dim))
    with pytest.raises(ValueError, match="x must be"):
        ens.act_values(torch.tensor([0, 1]), torch.zeros(3, SPEC.obs_dim))


def test_flat_accessors_round_trip() -> None:
    ens = SlotEnsemble(SPEC, 3, seed=0)
    f = init_flat(SPEC, 7)
    ens.set_slot_flat(1, f)
    assert torch.equal(ens.get_slot_flat(1), f)
    assert torch.equal(ens.get_slot_flat(0), init_flat(SPEC, 0))
    ens.load_flat_all(f)
    for i in range(3):
        assert torch.equal(ens.get_slot_flat(i), f)
    with pytest.raises(ValueError):
        ens.load_flat_all(f[:-1])


def test_sum_and_mean_flat_by_hand() -> None:
    spec = NetSpec(obs_dim=1, n_actions=1, hidden=())  # P = 2: one weight, one bias
    ens = SlotEnsemble(spec, 3, seed=0)
    for i, (w, b) in enumerate([(1.0, 2.0), (3.0, 4.0), (5.0, 9.0)]):
        ens.set_slot_flat(i, torch.tensor([w, b]))
    assert torch.equal(ens.sum_flat(), torch.tensor([9.0, 15.0]))
    assert torch.allclose(ens.mean_flat(), torch.tensor([3.0, 5.0]))
    # The layout of sum_flat is the layout of one slot: per layer W (in, out) then b.
    ens = distinct_ensemble(3)
    stacked = torch.stack([ens.get_slot_flat(i) for i in range(3)])
    torch.testing.assert_close(ens.sum_flat(), stacked.sum(0))


def test_state_dict_round_trip() -> None:
    a = distinct_ensemble(3)
    b = SlotEnsemble(SPEC, 3, seed=1)
    b.load_state_dict(a.state_dict())
    for i in range(3):
        assert torch.equal(a.get_slot_flat(i), b.get_slot_flat(i))
    assert set(a.state_dict()) == {"w0", "b0", "w1", "b1", "w2", "b2"}


@pytest.mark.parametrize("groups", [[2, 0, 2, 2, 1, 3, 0], [0], [1, 1, 1], [3, 2, 1, 0]], ids=str)
def test_group_ranks_counts_places_in_order_of_appearance(groups: list[int]) -> None:
    rank, width = group_ranks(np.array(groups, dtype=np.int64), 4)
    seen: dict[int, int] = {}
    for g, r in zip(groups, rank.tolist(), strict=True):
        assert r == seen.get(g, 0)  # 0 for a group's first item, then 1, 2, …
        seen[g] = r + 1
    assert width == max(seen.values())
