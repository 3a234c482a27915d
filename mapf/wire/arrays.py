"""numpy arrays as pydantic fields that travel as {dtype, shape, data} with raw bytes."""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import GetCoreSchemaHandler
from pydantic_core import core_schema

# Explicit byte order, so a big-endian producer would still be read right.
WIRE_DTYPES: dict[str, np.dtype[Any]] = {
    "bool": np.dtype("|b1"),
    "uint8": np.dtype("|u1"),
    "int8": np.dtype("|i1"),
    "int32": np.dtype("<i4"),
    "int64": np.dtype("<i8"),
    "float32": np.dtype("<f4"),
    "float64": np.dtype("<f8"),
}
MAX_NDIM = 6
MAX_ARRAY_BYTES = 1 << 30
_WIRE_KEYS = frozenset(("dtype", "shape", "data"))


def dtype_name(dt: np.dtype[Any]) -> str:
    """Allow-list name of a numpy dtype (byte order ignored), or ValueError."""
    for name, wire in WIRE_DTYPES.items():
        if dt.kind == wire.kind and dt.itemsize == wire.itemsize:
            return name
    raise ValueError(f"dtype {dt} is not one of {', '.join(WIRE_DTYPES)}")


def _castable(src: np.dtype[Any], dst: np.dtype[Any]) -> bool:
    # Producers may hand float64 rewards or int32 ids; never reinterpret bools as numbers.
    if src.kind == "f" and dst.kind == "f":
        return True
    return (src.kind == "b") == (dst.kind == "b") and bool(np.can_cast(src, dst, "safe"))


@dataclass(frozen=True)
class ArraySpec:
    """Pydantic marker: `Annotated[np.ndarray, ArraySpec(("int64",), ndim=1)]`.

    From code, an ndarray is accepted (cast safely to the first allowed dtype if needed,
    made C-contiguous). From the wire, only `{dtype, shape, data}` with an allowed dtype,
    `ndim` dims and len(data) == prod(shape) × itemsize; the result is a read-only view of
    `data` (no copy). Bool data must hold only 0/1 bytes.
    """

    dtypes: tuple[str, ...]
    ndim: int

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(self.validate)

    def validate(self, value: object) -> np.ndarray:
        if isinstance(value, np.ndarray):
            return self._from_numpy(value)
        if isinstance(value, Mapping):
            return self._from_wire(value)
        raise ValueError(f"expected an array {{dtype, shape, data}}, got {type(value).__name__}")

    def _from_numpy(self, a: np.ndarray) -> np.ndarray:
        if a.ndim != self.ndim:
            raise ValueError(f"expected {self.ndim}-D array, got shape {a.shape}")
        allowed = [WIRE_DTYPES[d] for d in self.dtypes]
        if not any(a.dtype.kind == d.kind and a.dtype.itemsize == d.itemsize for d in allowed):
            if not _castable(a.dtype, allowed[0]):
                raise ValueError(f"dtype {a.dtype} is not one of {', '.join(self.dtypes)}")
            a = a.astype(allowed[0])
        if a.nbytes > MAX_ARRAY_BYTES:
            raise ValueError(f"array of {a.nbytes} bytes exceeds {MAX_ARRAY_BYTES}")
        return np.ascontiguousarray(a)

    def _from_wire(self, d: Mapping[Any, Any]) -> np.ndarray:
        if d.keys() != _WIRE_KEYS:
            got = sorted(map(str, d))
            raise ValueError(f"array needs exactly keys dtype, shape, data; got {got}")
        name, shape, data = d["dtype"], d["shape"], d["data"]
        if type(name) is not str or name not in self.dtypes:
            raise ValueError(f"dtype {name!r} not allowed here (allowed: {', '.join(self.dtypes)})")
        if type(shape) is not list or len(shape) != self.ndim:
            raise ValueError(f"shape must be a list of {self.ndim} ints, got {shape!r}")
        for s in shape:
            if type(s) is not int or not 0 <= s <= MAX_ARRAY_BYTES:
                raise ValueError(f"shape entries must be ints in [0, 2**30], got {shape!r}")
        if type(data) is not bytes:
            raise ValueError(f"data must be bytes, got {type(data).__name__}")
        dt = WIRE_DTYPES[name]
        want = math.prod(shape) * dt.itemsize  # Python ints: no overflow
        if want != len(data):
            raise ValueError(f"shape {shape} of {name} needs {want} bytes, got {len(data)}")
        # translate() deletes 0/1 bytes in C: anything left means a bool that is not 0 or 1.
        if dt.kind == "b" and data.translate(None, b"\x00\x01"):
            raise ValueError("bool array holds bytes other than 0 and 1")
        return np.frombuffer(data, dtype=dt).reshape(shape)


def to_wire(a: np.ndarray) -> dict[str, Any]:
    """{dtype, shape, data}: data is a memoryview of the array's bytes (msgpack bin, no copy)."""
    name = dtype_name(a.dtype)
    wire = WIRE_DTYPES[name]
    if a.dtype != wire:
        a = a.astype(wire)
    a = np.ascontiguousarray(a)
    data: bytes | memoryview = a.data.cast("B") if a.size else b""
    return {"dtype": name, "shape": list(a.shape), "data": data}


def crc32(a: np.ndarray) -> int:
    """CRC-32 of an array's C-order bytes (what WeightsMsg/TargetMsg carry as checksum)."""
    a = np.ascontiguousarray(a)
    return zlib.crc32(a.data.cast("B")) if a.size else zlib.crc32(b"")


def summary(a: np.ndarray) -> dict[str, Any]:
    """{dtype, shape, min, max} for logs; min/max None when empty or not finite."""
    out: dict[str, Any] = {"dtype": dtype_name(a.dtype), "shape": list(a.shape)}
    lo: Any = None
    hi: Any = None
    if a.size:
        lo, hi = a.min().item(), a.max().item()
        if isinstance(lo, float):
            if math.isfinite(lo) and math.isfinite(hi):
                lo, hi = float(f"{lo:.7g}"), float(f"{hi:.7g}")  # float32 precision, not repr
            else:
                lo, hi = str(lo), str(hi)  # JSON has no NaN/inf
    out["min"], out["max"] = lo, hi
    return out
