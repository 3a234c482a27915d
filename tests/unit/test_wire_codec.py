"""Codec: every malformed payload (random, truncated, mistyped, misshapen) raises WireError only."""

from __future__ import annotations

import copy
import logging
from typing import Any

import msgpack
import numpy as np
import pytest

from mapf.wire.codec import Rejections, WireError, decode, encode
from mapf.wire.examples import examples, transitions
from mapf.wire.messages import MESSAGES, CtlMsg, Message, TransitionsMsg, WeightsMsg
from mapf.wire.seq import SeqTracker, Stamper

KINDS = sorted(MESSAGES)


def _reason(payload: Any, model: type[Message] | str | None = None, **kw: Any) -> str:
    """The WireError reason for `payload`; fails if decoding succeeds or raises anything else."""
    try:
        decode(model, payload, **kw)
    except WireError as e:
        assert e.reason in WireError.REASONS
        return e.reason
    raise AssertionError("decoded a malformed payload")


def _body(kind: str) -> dict[str, Any]:
    return msgpack.unpackb(encode(examples()[kind]))


def _pack(body: Any) -> bytes:
    return msgpack.packb(body, use_bin_type=True)


def test_random_bytes_never_escape_as_other_errors() -> None:
    rng = np.random.default_rng(0)
    for _ in range(3000):
        payload = rng.bytes(int(rng.integers(0, 300)))
        _reason(payload)
        _reason(payload, TransitionsMsg)


def test_random_msgpack_values_are_rejected() -> None:
    for v in [None, 1, -1, 2.5, "x", b"x", [], [1, 2], {}, {"kind": 1}, {1: 2}, True]:
        _reason(_pack(v))
    assert _reason(_pack({1: 2})) == "malformed"  # int map keys: strict_map_key
    assert _reason(_pack([1])) == "not_a_message"


@pytest.mark.parametrize("kind", KINDS)
def test_every_truncation_is_rejected(kind: str) -> None:
    payload = encode(examples(n=2)[kind])
    for cut in range(len(payload)):
        _reason(payload[:cut])
    assert _reason(payload + b"\x00") == "malformed"  # trailing bytes


@pytest.mark.parametrize("kind", KINDS)
def test_wrong_types_in_every_field(kind: str) -> None:
    body = _body(kind)
    wrongs: list[Any] = [None, "3", 1.5, -1, 2**64 - 1, [], {}, True, b"\x00", [1, "a"]]
    rejected = 0
    for field in body:
        for w in wrongs:
            mutant = dict(body, **{field: w})
            try:
                decode(None, _pack(mutant))
            except WireError:
                rejected += 1
    # Only a few mutants can be valid (None for an optional field, a list for contributors...).
    assert rejected >= 0.9 * len(body) * len(wrongs)


def _arrays(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(node, dict):
        if set(node) == {"dtype", "shape", "data"}:
            return [path]
        return [p for k, v in node.items() for p in _arrays(v, (*path, k))]
    return []


def _set(body: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    out = copy.deepcopy(body)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


@pytest.mark.parametrize("kind", [k for k in KINDS if _arrays(_body(k))])
def test_bad_arrays_are_rejected(kind: str) -> None:
    body = _body(kind)
    for path in _arrays(body):
        node: Any = body
        for k in path:
            node = node[k]
        a = dict(node)
        last = a["shape"][:-1] + [a["shape"][-1] + 1]
        bad_arrays: list[Any] = [
            {**a, "dtype": "float16"}, {**a, "dtype": "object"}, {**a, "dtype": 3},
            {**a, "dtype": "complex64"},
            {**a, "shape": [*a["shape"], 1]}, {**a, "shape": last},
            {**a, "shape": [-1] * len(a["shape"])}, {**a, "shape": [2**62] * len(a["shape"])},
            {**a, "shape": [1.0] * len(a["shape"])}, {**a, "shape": "x"},
            {**a, "data": a["data"] + b"\x00"}, {**a, "data": a["data"][:-1] or b"\x01"},
            {**a, "data": "text"}, {**a, "data": None},
            {k: v for k, v in a.items() if k != "data"}, {**a, "extra": 1},
            [a["dtype"], a["shape"], a["data"]], a["data"],
        ]
        # The same bytes under another allowed-size dtype must fail too (e.g. int64 as float64).
        other = {"float32": "int32", "int64": "float64", "uint8": "int8", "int8": "uint8",
                 "bool": "uint8"}[a["dtype"]]
        bad_arrays.append({**a, "dtype": other})
        for bad in bad_arrays:
            assert _reason(_pack(_set(body, path, bad))) == "invalid", (path, bad)


def test_bool_arrays_hold_only_zero_and_one() -> None:
    body = _body("transitions")
    dones = body["batch"]["dones"]
    dones["data"] = b"\x02" + dones["data"][1:]
    assert _reason(_pack(body)) == "invalid"


def test_inconsistent_shapes_across_fields_are_rejected() -> None:
    body = _body("obs")
    body["slots"] = {"dtype": "int64", "shape": [3], "data": b"\x00" * 24}
    assert _reason(_pack(body)) == "invalid"
    body = _body("transitions")
    body["spatial_shape"] = [2, 3, 9, 8]
    assert _reason(_pack(body)) == "invalid"


def test_size_is_checked_before_unpacking() -> None:
    assert _reason(b"\xff" * 2000, CtlMsg, max_bytes=1000) == "oversized"
    assert _reason(b"\xff" * (CtlMsg.MAX_BYTES + 1), CtlMsg) == "oversized"
    big = encode(transitions(64))
    assert _reason(big, TransitionsMsg, max_bytes=len(big) - 1) == "oversized"
    body = _body("ctl")
    body["reason"] = "x" * 2_000_000  # a ctl message beyond CtlMsg.MAX_BYTES, decoded as any
    assert _reason(_pack(body)) == "oversized"


def test_header_errors_have_their_own_reasons() -> None:
    body = _body("ctl")
    assert _reason(_pack({**body, "v": 2})) == "unknown_version"
    assert _reason(_pack({**body, "v": "1"})) == "unknown_version"
    assert _reason(_pack({k: v for k, v in body.items() if k != "v"})) == "unknown_version"
    assert _reason(_pack({**body, "kind": "nope"})) == "unknown_kind"
    assert _reason(_pack({k: v for k, v in body.items() if k != "kind"})) == "unknown_kind"
    assert _reason(encode(examples()["ctl"]), WeightsMsg) == "wrong_kind"
    assert _reason(_pack({**body, "seq": -1})) == "invalid"
    assert _reason(_pack({**body, "surprise": 1})) == "invalid"
    assert _reason("not bytes") == "not_bytes"


def test_deep_nesting_and_ext_types_are_rejected() -> None:
    assert _reason(b"\x91" * 100_000 + b"\x00") == "malformed"
    assert _reason(_pack(msgpack.ExtType(1, b"abc"))) == "malformed"
    body = _body("metrics")
    body["counters"] = {"x": [[[[[1]]]]]}
    assert _reason(_pack(body)) == "invalid"


def test_memoryview_and_bytearray_payloads_decode() -> None:
    p = encode(examples()["act"])
    assert decode("act", memoryview(p)).KIND == "act"
    assert decode("act", bytearray(p)).KIND == "act"


def test_rejections_count_by_reason_and_log_once(caplog: pytest.LogCaptureFixture) -> None:
    rej = Rejections(logging.getLogger("test.wire"))
    with caplog.at_level(logging.WARNING, logger="test.wire"):
        for _ in range(5):
            assert rej.decode(CtlMsg, "mapf/r/ctl/stop", b"junk") is None
        assert rej.decode(CtlMsg, "mapf/r/ctl/stop", encode(examples()["act"])) is None
        assert rej.decode(CtlMsg, "mapf/r/ctl/checkpoint", b"junk") is None
        ok = rej.decode(CtlMsg, "mapf/r/ctl/stop", encode(examples()["ctl"]))
    assert ok is not None and ok.verb == "checkpoint"
    assert rej.as_dict() == {"malformed": 6, "wrong_kind": 1}
    assert rej.total == 7
    assert len(caplog.records) == 3  # (stop, malformed), (stop, wrong_kind), (checkpoint, ...)


def test_seq_tracker_counts_gaps_reorders_and_restarts() -> None:
    t = SeqTracker()
    assert t.observe("a", 1, 5) == 0  # first sight sets the baseline
    assert t.observe("a", 1, 6) == 0
    assert t.observe("a", 1, 9) == 2
    assert t.observe("a", 1, 8) == 0  # late: reordered, not a loss
    assert t.observe("a", 0, 100) == 0  # an old incarnation
    assert t.observe("a", 2, 0) == 0  # restart
    assert t.observe("a", 2, 2) == 1
    assert t.observe("b", 1, 0) == 0
    assert t.counters() == {
        "seq_gaps": 3, "seq_stale": 1, "seq_reordered": 1, "producer_restarts": 1
    }


def test_stamper_counts_per_stream() -> None:
    s = Stamper("w1", epoch=7)
    assert [s.stamp("a")["seq"] for _ in range(3)] == [0, 1, 2]
    assert s.stamp("b") == {"producer": "w1", "epoch": 7, "seq": 0}
    assert Stamper("w2").epoch > 1_600_000_000_000  # ms since 1970
    with pytest.raises(ValueError):
        Stamper("bad/id")
