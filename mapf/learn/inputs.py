"""Observation plumbing: network input vectors and bit-packing of binary spatial observations."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch


def spatial_bits(shape: Sequence[int]) -> int:
    """Number of bits in one row of a spatial observation of per-row `shape`."""
    return int(np.prod(shape, dtype=np.int64))


def packed_nbytes(shape: Sequence[int]) -> int:
    """Bytes per row after `pack_spatial` of a per-row `shape`."""
    return (spatial_bits(shape) + 7) // 8


def _check_features(spatial: np.ndarray, features: np.ndarray) -> int:
    """The row count n, once `features` is known to be (n, F)."""
    n = int(spatial.shape[0])
    if features.ndim != 2 or features.shape[0] != n:
        raise ValueError(f"features must be (n={n}, F), got {features.shape}")
    return n


def to_input(spatial: np.ndarray, features: np.ndarray) -> np.ndarray:
    """float32 (n, D): each row's spatial bits flattened (C order), then its features."""
    n = _check_features(spatial, features)
    flat = spatial.reshape(n, -1)
    bits = flat.shape[1]
    # One allocation, two slice copies: no concatenate temporaries.
    out = np.empty((n, bits + features.shape[1]), dtype=np.float32)
    out[:, :bits] = flat
    out[:, bits:] = features
    return out


def input_tensor(spatial: np.ndarray, features: np.ndarray) -> torch.Tensor:
    """`to_input` as a torch tensor, converted by torch: its copies run on every intra-op
    thread, where numpy's bool-to-float conversion runs on one (80 against 190 µs per 1 024
    rows of the small preset)."""
    import torch  # here, not at the top: the env worker's image has no torch

    n = _check_features(spatial, features)
    bits_np = np.ascontiguousarray(spatial).reshape(n, -1)
    if bits_np.dtype == np.bool_:  # torch converts bool to float ~4× slower than uint8
        bits_np = bits_np.view(np.uint8)
    flat = torch.from_numpy(bits_np)
    feats = torch.from_numpy(np.ascontiguousarray(features))
    bits = flat.shape[1]
    out = torch.empty((n, bits + feats.shape[1]), dtype=torch.float32)
    out[:, :bits].copy_(flat)
    out[:, bits:].copy_(feats)
    return out


def pack_spatial(spatial: np.ndarray) -> np.ndarray:
    """uint8 (n, nbytes): each row's bits (flattened, C order) packed big-endian, zero-padded."""
    if spatial.ndim < 1:
        raise ValueError("spatial must have a leading row axis")
    # An explicit row length, so an empty batch (n = 0) packs to (0, nbytes) too.
    flat = spatial.reshape(spatial.shape[0], spatial_bits(spatial.shape[1:]))
    if flat.dtype != np.bool_:
        flat = flat != 0
    return np.packbits(flat, axis=1)


def unpack_spatial(packed: np.ndarray, shape: Sequence[int]) -> np.ndarray:
    """bool (n, *shape) from `pack_spatial` output; `shape` is the per-row shape."""
    shape = tuple(int(s) for s in shape)
    bits = spatial_bits(shape)
    if packed.ndim != 2 or packed.shape[1] != (bits + 7) // 8:
        raise ValueError(
            f"packed must be (n, {(bits + 7) // 8}) for row shape {shape}, got {packed.shape}"
        )
    if packed.dtype != np.uint8:
        raise ValueError(f"packed must be uint8, got {packed.dtype}")
    unpacked = np.unpackbits(packed, axis=1, count=bits)
    # unpackbits yields 0/1 bytes, which are valid numpy bools: a view, not a copy.
    return unpacked.view(np.bool_).reshape((packed.shape[0], *shape))
