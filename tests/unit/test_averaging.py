"""θ⁻ averaging: slot-weighted mean of per-worker partial sums."""

from __future__ import annotations

import pytest
import torch

from mapf.learn.averaging import slot_weighted_mean
from mapf.learn.ensemble import NetSpec, SlotEnsemble, init_flat


def test_hand_example() -> None:
    # worker A: one slot θ = (2, 4); worker B: two slots summing to (9, 3).
    got = slot_weighted_mean([torch.tensor([2.0, 4.0]), torch.tensor([9.0, 3.0])], [1, 2])
    torch.testing.assert_close(got, torch.tensor([11.0 / 3.0, 7.0 / 3.0]))
    # A plain mean of the workers' means would be ((2 + 4.5)/2, (4 + 1.5)/2): different.
    assert not torch.allclose(got, torch.tensor([3.25, 2.75]))


def test_partial_sums_equal_full_mean() -> None:
    spec = NetSpec(obs_dim=6, n_actions=3, hidden=(5,))
    n = 7
    full = SlotEnsemble(spec, n, seed=0)
    for i in range(n):
        full.set_slot_flat(i, init_flat(spec, 50 + i))
    # Three workers holding slots [0, 2), [2, 3), [3, 7) of the same team.
    sums, counts = [], []
    for lo, hi in [(0, 2), (2, 3), (3, 7)]:
        worker = SlotEnsemble(spec, hi - lo, seed=0)
        for j, i in enumerate(range(lo, hi)):
            worker.set_slot_flat(j, full.get_slot_flat(i))
        sums.append(worker.sum_flat())
        counts.append(worker.n_slots)
    hand = torch.stack([full.get_slot_flat(i) for i in range(n)]).mean(0)
    torch.testing.assert_close(slot_weighted_mean(sums, counts), hand)
    torch.testing.assert_close(full.mean_flat(), hand)


def test_zero_count_worker_is_ignored() -> None:
    got = slot_weighted_mean([torch.tensor([4.0]), torch.zeros(1)], [2, 0])
    torch.testing.assert_close(got, torch.tensor([2.0]))


def test_errors() -> None:
    with pytest.raises(ValueError, match="no partial sums"):
        slot_weighted_mean([], [])
    with pytest.raises(ValueError, match="counts"):
        slot_weighted_mean([torch.zeros(2)], [1, 2])
    with pytest.raises(ValueError, match="shape"):
        slot_weighted_mean([torch.zeros(2), torch.zeros(3)], [1, 1])
    with pytest.raises(ValueError, match="total slot count is 0"):
        slot_weighted_mean([torch.zeros(2)], [0])
    with pytest.raises(ValueError, match="non-negative"):
        slot_weighted_mean([torch.zeros(2), torch.zeros(2)], [3, -1])
