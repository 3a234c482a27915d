"""zenoh-cli decoder plugin: `zenoh subscribe -k 'mapf/**' --decoder mapf` prints JSON lines."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from pydantic import BaseModel

from mapf.wire.arrays import summary
from mapf.wire.codec import DEFAULT_MAX_BYTES, WireError
from mapf.wire.codec import decode as decode_msg
from mapf.wire.messages import Message, TargetMsg, WeightsMsg

_MAX_LIST = 16  # longer lists (e.g. contributors) print as a count and the first few


def _scalar(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)  # JSON has no NaN/inf
    return v


def _fields(model: BaseModel, flat: str | None = None, checksum: int = 0) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in type(model).model_fields:
        v = getattr(model, name)
        if name == flat:
            # θ or Σθ: a checksum identifies it; min/max of 400 k weights says nothing.
            out[name] = {"dtype": "float32", "len": int(v.shape[0]), "crc32": f"{checksum:08x}"}
        elif isinstance(v, np.ndarray):
            out[name] = summary(v)
        elif isinstance(v, BaseModel):
            out[name] = _fields(v)
        elif isinstance(v, dict):
            out[name] = {str(k): _scalar(x) for k, x in v.items()}
        elif isinstance(v, list | tuple):
            items = [_scalar(x) for x in v]
            out[name] = items if len(items) <= _MAX_LIST else {
                "count": len(items), "first": items[:_MAX_LIST]
            }
        else:
            out[name] = _scalar(v)
    return out


def describe(key: object, value: Any) -> dict[str, Any]:
    """A JSON-ready summary of one payload: key, type, header, fields; or an "error" entry."""
    k = str(key)
    size = len(value) if isinstance(value, bytes | bytearray) else None
    try:
        msg: Message = decode_msg(None, value, max_bytes=DEFAULT_MAX_BYTES)
    except WireError as e:
        return {"key": k, "error": e.reason, "detail": e.detail[:300], "bytes": size}
    if isinstance(msg, WeightsMsg):
        fields = _fields(msg, "theta_sum", msg.checksum)
    elif isinstance(msg, TargetMsg):
        fields = _fields(msg, "theta", msg.checksum)
    else:
        fields = _fields(msg)
    fields.pop("checksum", None)  # shown inside the θ summary
    return {"key": k, "type": msg.KIND, "bytes": size, **fields}


def decode(key: object, value: bytes) -> str:
    """One JSON line for one sample (zenoh-cli's decoder signature); never raises."""
    try:
        return json.dumps(describe(key, value), separators=(",", ":"), allow_nan=False)
    except Exception as e:  # the CLI skips a sample whose decoder raises: print why instead
        detail = f"{type(e).__name__}: {e}"
        return json.dumps({"key": str(key), "error": "decoder", "detail": detail})
