"""Replay table: FIFO order, bit-packing, sampling, the Reverb-style limiter, atomic checkpoints."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from mapf.learn.inputs import pack_spatial, to_input, unpack_spatial
from mapf.learn.rate_limit import SampleToInsertRatio
from mapf.learn.replay import ReplayTable, TransitionBatch

SHAPE = (2, 3, 3, 3)  # 54 bits -> 7 bytes: not a multiple of 8
N_FEAT = 3


def make_batch(ids: np.ndarray | range | list[int]) -> TransitionBatch:
    """Transitions whose every field is a function of its id, so any row can be checked."""
    ids = np.asarray(ids, dtype=np.int64)
    bits = np.arange(np.prod(SHAPE))
    spatial = ((ids[:, None] * 7 + bits[None]) % 3 == 0).reshape(len(ids), *SHAPE)
    next_spatial = ((ids[:, None] * 5 + bits[None]) % 4 == 1).reshape(len(ids), *SHAPE)
    feats = (ids[:, None] + np.arange(N_FEAT)[None] / 10).astype(np.float32)
    return TransitionBatch(
        spatial=spatial,
        features=feats,
        actions=ids % 5,
        rewards=ids.astype(np.float32),
        next_spatial=next_spatial,
        next_features=-feats,
        dones=ids % 2 == 0,
    )


def assert_batches_equal(a: TransitionBatch, b: TransitionBatch) -> None:
    for name in a.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def stored_ids(table: ReplayTable) -> list[int]:
    return table._data["rewards"][: table.size].astype(int).tolist()


@pytest.mark.parametrize("shape", [(1,), (7,), (8,), (9,), (2, 3, 5, 5), (3, 1, 13)])
def test_pack_round_trip(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(sum(shape))
    x = rng.random((5, *shape)) < 0.5
    packed = pack_spatial(x)
    assert packed.dtype == np.uint8 and packed.shape == (5, (int(np.prod(shape)) + 7) // 8)
    back = unpack_spatial(packed, shape)
    assert back.dtype == np.bool_ and back.shape == x.shape
    np.testing.assert_array_equal(back, x)


def test_unpack_rejects_wrong_width() -> None:
    with pytest.raises(ValueError):
        unpack_spatial(np.zeros((2, 3), np.uint8), (2, 3, 3, 3))


def test_to_input_layout() -> None:
    spatial = np.zeros((2, 2, 1, 2, 2), bool)
    spatial[1, 1, 0, 0, 1] = True  # flattened index 4 + 1 = 5
    feats = np.array([[0.5, 1.0], [2.0, -3.0]], np.float32)
    x = to_input(spatial, feats)
    assert x.dtype == np.float32 and x.shape == (2, 10)
    expect = np.zeros((2, 10), np.float32)
    expect[1, 5] = 1.0
    expect[:, 8:] = feats
    np.testing.assert_array_equal(x, expect)
    np.testing.assert_array_equal(to_input(spatial.reshape(2, -1), feats), x)


def test_fifo_overwrite_order() -> None:
    table = ReplayTable(5, SHAPE, N_FEAT)
    table.insert(make_batch(range(3)))
    assert stored_ids(table) == [0, 1, 2] and table.size == 3
    table.insert(make_batch(range(3, 7)))  # 5 and 6 overwrite the oldest, 0 and 1
    assert stored_ids(table) == [5, 6, 2, 3, 4]
    assert (table.size, table.inserts, table.pos) == (5, 7, 2)


def test_insert_bigger_than_capacity_keeps_newest() -> None:
    table = ReplayTable(5, SHAPE, N_FEAT)
    table.insert(make_batch(range(2)))
    table.insert(make_batch(range(2, 14)))
    assert sorted(stored_ids(table)) == [9, 10, 11, 12, 13]
    # The ring continues as if rows had been written one by one: next write replaces 9.
    table.insert(make_batch([14]))
    assert sorted(stored_ids(table)) == [10, 11, 12, 13, 14]
    assert (table.size, table.inserts) == (5, 15)


def test_ring_matches_row_by_row_writes_for_any_batch_sizes() -> None:
    """Every slot holds what writing the rows one at a time would leave there (wraps included)."""
    capacity, rng = 7, np.random.default_rng(3)
    table, expected, next_id, pos = ReplayTable(capacity, SHAPE, N_FEAT), [-1] * capacity, 0, 0
    for _ in range(60):
        n = int(rng.integers(0, 3 * capacity))
        table.insert(make_batch(range(next_id, next_id + n)))
        for i in range(next_id, next_id + n):
            expected[pos], pos = i, (pos + 1) % capacity
        next_id += n
        size = min(next_id, capacity)
        assert stored_ids(table) == expected[:size] and table.pos == pos
    stored = table._data["spatial"][:capacity]
    assert (stored == make_batch(expected).pack().spatial).all()


def test_sample_returns_only_inserted_transitions_intact() -> None:
    table = ReplayTable(8, SHAPE, N_FEAT, seed=1)
    table.insert(make_batch(range(20)))  # ids 12..19 remain
    got = table.sample(400)
    assert len(got) == 400 and table.samples == 400
    ids = got.rewards.astype(int)
    assert set(ids.tolist()) == set(range(12, 20))  # uniform: every stored one shows up
    assert_batches_equal(got, make_batch(ids))  # each row is one whole inserted transition


def test_sample_empty_raises() -> None:
    table = ReplayTable(4, SHAPE, N_FEAT)
    assert not table.can_sample(1)
    with pytest.raises(RuntimeError, match="empty"):
        table.sample(1)


def test_insert_packed_and_sample_packed() -> None:
    table = ReplayTable(4, SHAPE, N_FEAT)
    table.insert_packed(make_batch(range(3)).pack())
    packed = table.sample_packed(5)
    assert packed.spatial.dtype == np.uint8 and packed.spatial.shape == (5, 7)
    assert_batches_equal(packed.unpack(SHAPE), make_batch(packed.rewards.astype(int)))
    bad = make_batch(range(2)).pack()
    bad.spatial = bad.spatial[:, :-1]
    with pytest.raises(ValueError, match="spatial"):
        table.insert_packed(bad)


def test_split_gives_equal_consecutive_parts() -> None:
    packed = make_batch(range(6)).pack()
    parts = packed.split(3)
    assert [len(p) for p in parts] == [2, 2, 2]
    for i, part in enumerate(parts):
        assert_batches_equal(part.unpack(SHAPE), make_batch(range(2 * i, 2 * i + 2)))
    with pytest.raises(ValueError, match="cannot split 6 transitions into 4"):
        packed.split(4)


def test_concat() -> None:
    cat = TransitionBatch.concat([make_batch(range(2)), make_batch(range(2, 5))])
    assert len(cat) == 5
    assert_batches_equal(cat, make_batch(range(5)))


def test_limiter_hand_worked() -> None:
    # SPI 2, min size 3, buffer 4: min_diff = 2·3 − 4 = 2, max_diff = 2·3 + 4 = 10.
    lim = SampleToInsertRatio(samples_per_insert=2.0, min_size_to_sample=3, error_buffer=4.0)
    assert (lim.min_diff, lim.max_diff) == (2.0, 10.0)
    table = ReplayTable(100, SHAPE, N_FEAT, limiter=lim)
    assert table.can_insert(3)  # size + n ≤ min size: free
    table.insert(make_batch(range(2)))
    assert not table.can_sample(1)  # min-size gate: size 2 < 3 although diff = 4 ≥ 2 + 1
    table.insert(make_batch([2]))  # inserts 3, diff = 6
    assert table.can_sample(4)  # 6 − 4 = 2 ≥ 2
    assert not table.can_sample(5)  # 6 − 5 = 1 < 2
    assert table.can_insert(2)  # (3 + 2)·2 − 0 = 10 ≤ 10
    assert not table.can_insert(3)  # (3 + 3)·2 = 12 > 10: inserts wait for samples
    table.sample(4)  # samples 4, diff = 2
    assert not table.can_sample(1)  # 2 − 1 < 2: samples wait for inserts
    assert table.can_insert(4)  # 7·2 − 4 = 10 ≤ 10
    assert not table.can_insert(5)  # 8·2 − 4 = 12 > 10
    table.insert(make_batch(range(3, 5)))  # inserts 5, diff = 6
    assert table.can_sample(4) and not table.can_sample(5)


def test_limiter_validation() -> None:
    with pytest.raises(ValueError):
        SampleToInsertRatio(4.0, 10, error_buffer=2.0)  # narrower than SPI: could deadlock
    with pytest.raises(ValueError):
        SampleToInsertRatio(1.0, 0, error_buffer=5.0)
    with pytest.raises(ValueError, match="capacity"):
        ReplayTable(5, SHAPE, N_FEAT, limiter=SampleToInsertRatio(1.0, 10, 5.0))


@pytest.mark.parametrize("n_inserted", [3, 13])  # partly filled, and wrapped around
def test_save_load_round_trip(tmp_path: Path, n_inserted: int) -> None:
    lim = SampleToInsertRatio(2.0, 2, 50.0)
    table = ReplayTable(6, SHAPE, N_FEAT, seed=4, limiter=lim)
    table.insert(make_batch(range(n_inserted)))
    table.sample(7)
    path = tmp_path / "replay.npz"
    table.save(path)
    loaded = ReplayTable.load(path)
    assert (loaded.size, loaded.pos, loaded.inserts, loaded.samples) == (
        table.size,
        table.pos,
        table.inserts,
        table.samples,
    )
    assert loaded.capacity == 6 and loaded.spatial_shape == SHAPE and loaded.limiter == lim
    assert stored_ids(loaded) == stored_ids(table)
    assert_batches_equal(loaded.sample(9), table.sample(9))  # rng continues identically
    loaded.insert(make_batch([100]))
    table.insert(make_batch([100]))
    assert stored_ids(loaded) == stored_ids(table)


def test_save_is_atomic_and_leaves_no_temp_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    table = ReplayTable(4, SHAPE, N_FEAT)
    table.insert(make_batch(range(2)))
    path = tmp_path / "replay.npz"
    table.save(path)
    table.save(path)  # overwrite in place
    assert os.listdir(tmp_path) == ["replay.npz"]

    table.insert(make_batch(range(2, 4)))

    def broken_replace(src: str, dst: str) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk gone"):
        table.save(path)
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ["replay.npz"]  # temp file cleaned up
    assert ReplayTable.load(path).size == 2  # the old checkpoint is intact


def test_load_rejects_foreign_file(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    np.savez(path, meta=np.array('{"format": "something-else"}'))
    with pytest.raises(ValueError, match="not a replay checkpoint"):
        ReplayTable.load(path)


def test_empty_batch_packs_to_zero_rows() -> None:
    from mapf.learn.inputs import pack_spatial, unpack_spatial

    packed = pack_spatial(np.zeros((0, 2, 3, 9, 9), dtype=bool))
    assert packed.shape == (0, 61) and packed.dtype == np.uint8
    assert unpack_spatial(packed, (2, 3, 9, 9)).shape == (0, 2, 3, 9, 9)
