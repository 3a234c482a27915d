"""Slots pulled toward θ⁻ at each round; training patterns keep only reachable goals."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mapf.learn.ensemble import NetSpec, SlotEnsemble
from mapf.world.patterns import coverable, random_pattern


def _drifted(n_slots: int = 3) -> SlotEnsemble:
    ens = SlotEnsemble(NetSpec(4, 2, (3,)), n_slots, seed=0)
    for i in range(n_slots):
        ens.set_slot_flat(i, torch.full((ens.spec.n_params,), float(i)))
    return ens


def test_pull_moves_each_slot_the_given_fraction() -> None:
    ens = _drifted()
    target = torch.full((ens.spec.n_params,), 10.0)
    ens.pull_toward(target, 0.25)
    for i in range(3):
        assert torch.allclose(ens.get_slot_flat(i), torch.full_like(target, i + 0.25 * (10 - i)))


def test_full_pull_is_a_reset_and_zero_pull_changes_nothing() -> None:
    ens = _drifted()
    before = [ens.get_slot_flat(i) for i in range(3)]
    ens.pull_toward(torch.zeros(ens.spec.n_params), 0.0)
    assert all(torch.equal(before[i], ens.get_slot_flat(i)) for i in range(3))
    mean = ens.mean_flat()
    ens.pull_toward(mean, 1.0)
    assert all(torch.equal(ens.get_slot_flat(i), mean) for i in range(3))
    with pytest.raises(ValueError):
        ens.pull_toward(mean, 1.5)


def test_filled_square_keeps_only_its_rim() -> None:
    mask = np.zeros((9, 9), dtype=bool)
    mask[2:7, 2:7] = True  # 5x5 filled: the inner 3x3 is walled in by its own rim
    kept = coverable(mask)
    expected = mask.copy()
    expected[3:6, 3:6] = False
    assert np.array_equal(kept, expected)


def test_goal_sealed_against_the_border_is_dropped() -> None:
    mask = np.zeros((6, 6), dtype=bool)
    mask[0, 1] = mask[1, 0] = True
    mask[0, 0] = True  # corner goal: its only neighbours are goals and the wall
    kept = coverable(mask)
    assert not kept[0, 0] and kept[0, 1] and kept[1, 0]


def test_random_patterns_are_fully_coverable() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        mask = random_pattern(rng, 24, 24, 40, 4)
        assert np.array_equal(coverable(mask), mask)
