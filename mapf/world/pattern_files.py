"""Goal masks from files: a .npy mask or an image, resized so thin lines survive."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mapf.world.shapes import check_size


def _resize_axis(m: np.ndarray, n: int, axis: int) -> np.ndarray:
    """Resize a bool mask along one axis: nearest when growing, any-of-block when shrinking."""
    src = m.shape[axis]
    if n >= src:
        return np.take(m, ((np.arange(n) + 0.5) * src / n).astype(np.int64), axis=axis)
    starts = (np.arange(n) * src) // n  # distinct because src > n, so blocks partition the axis
    return np.logical_or.reduceat(m, starts, axis=axis)


def resize_mask(mask: np.ndarray, height: int, width: int) -> np.ndarray:
    """Resize a bool mask so thin lines survive shrinking (a cell is on if any source pixel is)."""
    return _resize_axis(_resize_axis(mask, height, 0), width, 1)


def _read_npy(path: Path) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise ValueError(f"{path}: not a plain .npy array ({exc})") from exc
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"{path}: expected a single array, got {type(arr).__name__}")
    if arr.ndim != 2:
        raise ValueError(f"{path}: expected a 2-D mask, got shape {arr.shape}")
    if arr.dtype == bool:
        return arr
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{path}: expected a bool or 0/1 numeric mask, got dtype {arr.dtype}")
    if not np.isin(arr, (0, 1)).all():
        raise ValueError(f"{path}: numeric mask must contain only 0 and 1")
    return arr.astype(bool)


def _read_image(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            rgba = np.asarray(im.convert("RGBA"), dtype=np.float64)
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"{path}: not a readable image ({exc})") from exc
    lum = 0.299 * rgba[..., 0] + 0.587 * rgba[..., 1] + 0.114 * rgba[..., 2]
    return (lum < 128) & (rgba[..., 3] >= 128)  # dark, opaque pixels are goals


def load_pattern_file(path: str | os.PathLike[str], height: int, width: int) -> np.ndarray:
    """Bool (H, W) goal mask from a .npy mask or an image (dark opaque pixels are goals)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"pattern file not found: {p}")
    check_size(height, width)
    mask = _read_npy(p) if p.suffix.lower() == ".npy" else _read_image(p)
    if not mask.any():
        raise ValueError(f"{p}: the pattern has no goal cells")
    return resize_mask(mask, height, width)
