"""msgpack encode/decode of wire messages; every malformed payload raises WireError."""

from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import Any, TypeVar, overload

import msgpack
import numpy as np
from pydantic import BaseModel, ValidationError

from mapf.wire.arrays import to_wire
from mapf.wire.messages import MESSAGES, Message

M = TypeVar("M", bound=Message)
DEFAULT_MAX_BYTES = max(m.MAX_BYTES for m in MESSAGES.values())
log = logging.getLogger("mapf.wire")


class WireError(Exception):
    """A payload that is not a valid message; `reason` is a short stable tag for counting."""

    REASONS = (
        "oversized", "not_bytes", "malformed", "not_a_message", "unknown_kind", "wrong_kind",
        "unknown_version", "invalid",
    )

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


def _plain(model: BaseModel) -> dict[str, Any]:
    # A direct walk over the fields: model_dump would copy arrays through its serializers.
    out: dict[str, Any] = {}
    for name in type(model).model_fields:
        out[name] = _value(getattr(model, name))
    return out


def _value(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return to_wire(v)
    if isinstance(v, BaseModel):
        return _plain(v)
    return v


def encode(msg: Message) -> bytes:
    """msgpack bytes of `msg`: a map with `kind`, the header and fields; arrays as raw bin."""
    body = _plain(msg)
    body["kind"] = msg.KIND
    return msgpack.packb(body, use_bin_type=True)


@overload
def decode(kind_or_model: type[M], payload: Any, max_bytes: int | None = None) -> M: ...
@overload
def decode(kind_or_model: str | None, payload: Any, max_bytes: int | None = None) -> Message: ...
def decode(
    kind_or_model: type[Message] | str | None, payload: Any, max_bytes: int | None = None
) -> Message:
    """The message in `payload`, checked against a model (or a kind; None = any kind).

    Size is checked before unpacking: `max_bytes`, else the model's MAX_BYTES. Raises
    WireError, and only WireError, for anything that is not a valid message.
    """
    expected: type[Message] | None
    if isinstance(kind_or_model, str):
        if kind_or_model not in MESSAGES:
            raise ValueError(f"unknown message kind {kind_or_model!r}")  # caller's bug
        expected = MESSAGES[kind_or_model]
    else:
        expected = kind_or_model
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise WireError("not_bytes", type(payload).__name__)
    limit = max_bytes if max_bytes is not None else (
        expected.MAX_BYTES if expected is not None else DEFAULT_MAX_BYTES
    )
    size = payload.nbytes if isinstance(payload, memoryview) else len(payload)
    if size > limit:
        raise WireError("oversized", f"{size} bytes > limit {limit}")
    try:
        # ext types and non-str map keys are never ours; the len-derived limits bound allocation.
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True, max_ext_len=0)
    except Exception as e:  # msgpack raises ValueError, ExtraData, FormatError, StackError, ...
        raise WireError("malformed", f"{type(e).__name__}: {e}") from None
    if not isinstance(body, dict):
        raise WireError("not_a_message", f"top level is {type(body).__name__}, not a map")
    kind = body.pop("kind", None)
    model = MESSAGES.get(kind) if isinstance(kind, str) else None
    if model is None:
        raise WireError("unknown_kind", repr(kind)[:64])
    if expected is not None and model is not expected:
        raise WireError("wrong_kind", f"got {kind}, expected {expected.KIND}")
    if max_bytes is None and size > model.MAX_BYTES:
        raise WireError("oversized", f"{size} bytes > {kind} limit {model.MAX_BYTES}")
    v = body.get("v")
    if type(v) is not int or v not in model.VERSIONS:
        raise WireError("unknown_version", f"{kind} v={v!r}, known {list(model.VERSIONS)}")
    try:
        return model.model_validate(body)
    except ValidationError as e:
        raise WireError("invalid", _brief(e)) from None
    except Exception as e:  # a validator bug must still not escape as another type
        raise WireError("invalid", f"{type(e).__name__}: {e}") from None


def _brief(e: ValidationError) -> str:
    errs = e.errors(include_url=False, include_input=False)
    parts = [f"{'.'.join(map(str, x['loc'])) or '<root>'}: {x['msg']}" for x in errs[:3]]
    more = f" (+{len(errs) - 3} more)" if len(errs) > 3 else ""
    return "; ".join(parts) + more


class Rejections:
    """Counts rejected payloads by reason; logs the first of each (key, reason), not every one.

    Thread-safe, so a zenoh callback or a worker thread may record. Services use it as
    `msg = rejections.decode(Model, key, payload)` and carry on when it returns None.
    """

    MAX_LOGGED = 10_000  # bound the memory of the log-once set

    def __init__(self, logger: logging.Logger | None = None) -> None:
        self.log = logger or log
        self.by_reason: Counter[str] = Counter()
        self._logged: set[tuple[str, str]] = set()
        self._lock = threading.Lock()

    def record(self, key: object, err: WireError) -> None:
        k = str(key)
        with self._lock:
            self.by_reason[err.reason] += 1
            first = (k, err.reason) not in self._logged and len(self._logged) < self.MAX_LOGGED
            if first:
                self._logged.add((k, err.reason))
        if first:
            self.log.warning("rejected message on %s: %s (further ones only counted)", k, err)

    def decode(
        self, model: type[M], key: object, payload: Any, max_bytes: int | None = None
    ) -> M | None:
        """`decode(model, payload)`, or None after recording the WireError."""
        try:
            return decode(model, payload, max_bytes)
        except WireError as e:
            self.record(key, e)
            return None

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.by_reason.values())

    def as_dict(self) -> dict[str, int]:
        with self._lock:
            return dict(self.by_reason)
