"""Body-id membership by lookup table agrees with np.isin, including the cases it hands back."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.learn.acting import isin_ids


@pytest.mark.parametrize("seed", range(20))
def test_isin_ids_equals_np_isin_on_random_ids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ids = rng.integers(0, 40, size=rng.integers(0, 15))
    among = rng.integers(0, 40, size=rng.integers(0, 15))
    np.testing.assert_array_equal(isin_ids(ids, among), np.isin(ids, among))


@pytest.mark.parametrize(
    ("ids", "among"),
    [([-1, 0, 3], [0, -1]), ([5], []), ([], [1, 2]), ([1 << 30, 2], [2]), ([7, 7], [7])],
    ids=["negative", "none_among", "no_ids", "huge", "repeats"],
)
def test_isin_ids_edge_cases(ids: list[int], among: list[int]) -> None:
    a, b = np.array(ids, dtype=np.int64), np.array(among, dtype=np.int64)
    got = isin_ids(a, b)
    assert got.dtype == np.bool_ and got.shape == a.shape
    np.testing.assert_array_equal(got, np.isin(a, b))
