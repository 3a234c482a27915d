"""Messages: every kind round-trips through the codec; construction checks shapes and types."""

from __future__ import annotations

import types
from typing import Any

import numpy as np
import pytest
from pydantic import BaseModel, ValidationError

from mapf.learn.replay import ReplayTable
from mapf.wire.arrays import crc32
from mapf.wire.codec import decode, encode
from mapf.wire.examples import HEADER, SPATIAL, examples, packed_arrays, transitions, weights
from mapf.wire.keys import CTL_VERBS
from mapf.wire.messages import (
    MESSAGES,
    ActMsg,
    CtlMsg,
    Message,
    ObsMsg,
    SampleReply,
    TargetMsg,
    TransitionsMsg,
    WeightsMsg,
    WireSpec,
)


def assert_same(a: Any, b: Any) -> None:
    if isinstance(a, BaseModel):
        assert type(a) is type(b)
        for name in type(a).model_fields:
            assert_same(getattr(a, name), getattr(b, name))
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b)
    else:
        assert a == b


def test_every_kind_has_an_example() -> None:
    assert set(examples()) == set(MESSAGES)


@pytest.mark.parametrize("kind", sorted(MESSAGES))
def test_round_trip(kind: str) -> None:
    msg = examples()[kind]
    back = decode(type(msg), encode(msg))
    assert_same(msg, back)
    assert_same(msg, decode(None, encode(msg)))
    assert_same(msg, decode(kind, encode(msg)))


def test_decoded_arrays_are_read_only_views() -> None:
    msg = decode(TransitionsMsg, encode(transitions(8)))
    assert not msg.batch.spatial.flags.writeable
    assert msg.batch.spatial.base is not None  # a view of the payload, not a copy


def test_empty_batches_round_trip() -> None:
    msg = transitions(0)
    assert len(decode(TransitionsMsg, encode(msg)).batch) == 0


def test_transitions_feed_the_replay_table() -> None:
    msg = decode(TransitionsMsg, encode(transitions(16)))
    table = ReplayTable(100, msg.spatial_shape, n_features=msg.batch.features.shape[1])
    table.insert_packed(msg.batch.packed())
    assert len(table) == 16
    got = table.sample(4)
    assert got.spatial.shape == (4, *SPATIAL)


def test_packed_arrays_wrap_a_packed_batch() -> None:
    b = packed_arrays(5).packed()
    again = type(packed_arrays(1)).of(b).packed()
    for name in ("spatial", "features", "actions", "rewards", "next_spatial", "dones"):
        assert np.array_equal(getattr(b, name), getattr(again, name))


def test_ctl_verbs_match_the_keys() -> None:
    assert set(CTL_VERBS) == set(CtlMsg.model_fields["verb"].annotation.__args__)  # type: ignore[union-attr]


def test_wire_spec_matches_netspec_layout() -> None:
    spec = WireSpec.of(types.SimpleNamespace(obs_dim=495, n_actions=5, hidden=(256, 256)))
    assert spec.n_params == 495 * 256 + 256 + 256 * 256 + 256 + 256 * 5 + 5


def _obs(**kw: Any) -> ObsMsg:
    base = examples()["obs"].model_dump()
    base.update(kw)
    return ObsMsg(**base)


def test_obs_rows_must_agree() -> None:
    with pytest.raises(ValidationError, match="row counts differ"):
        _obs(slots=np.zeros(3, np.int64))
    with pytest.raises(ValidationError, match="needs 61"):
        _obs(obs=np.zeros((4, 60), np.uint8))
    with pytest.raises(ValidationError, match="slots must be >= 0"):
        _obs(slots=np.array([0, -1, 0, 0]))
    with pytest.raises(ValidationError, match="body_ids must be >= 0"):
        _obs(body_ids=np.array([0, 1, -2, 3]))
    with pytest.raises(ValidationError, match="epsilon"):
        _obs(epsilon=1.5)


def test_dtypes_are_cast_only_when_safe() -> None:
    msg = _obs(rewards=np.zeros(4, np.float64), body_ids=np.arange(4, dtype=np.int32))
    assert msg.rewards.dtype == np.float32 and msg.body_ids.dtype == np.int64
    with pytest.raises(ValidationError, match="dtype"):
        _obs(body_ids=np.zeros(4, bool))
    with pytest.raises(ValidationError, match="dtype"):
        _obs(body_ids=np.zeros(4, np.float32))
    with pytest.raises(ValidationError, match="2-D"):
        _obs(features=np.zeros(4, np.float32))


def test_header_is_strict() -> None:
    with pytest.raises(ValidationError):
        CtlMsg(producer="p", epoch="1", seq=0, verb="stop")  # type: ignore[arg-type]
    with pytest.raises(ValidationError):
        CtlMsg(producer="p", epoch=np.int64(1), seq=0, verb="stop")  # type: ignore[arg-type]
    with pytest.raises(ValidationError):
        CtlMsg(producer="a/b", epoch=1, seq=0, verb="stop")
    with pytest.raises(ValidationError):
        CtlMsg(producer="p", epoch=-1, seq=0, verb="stop")
    with pytest.raises(ValidationError, match="unknown version"):
        CtlMsg(producer="p", epoch=1, seq=0, verb="stop", v=2)
    with pytest.raises(ValidationError):
        CtlMsg(producer="p", epoch=1, seq=0, verb="reboot")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="Extra"):
        CtlMsg(producer="p", epoch=1, seq=0, verb="stop", extra=1)  # type: ignore[call-arg]


def test_actions_must_be_valid_moves() -> None:
    with pytest.raises(ValidationError, match="actions must be in"):
        ActMsg(**HEADER, env="e", episode=0, step=0, body_ids=np.arange(2),
               actions=np.array([0, 5], np.int8))


def test_weights_checksum_and_length_are_checked() -> None:
    w = weights()
    with pytest.raises(ValidationError, match="checksum"):
        WeightsMsg(**{**w.model_dump(), "checksum": (w.checksum + 1) % 2**32})
    short = w.theta_sum[:-1]
    with pytest.raises(ValidationError, match="parameters"):
        WeightsMsg(**{**w.model_dump(), "theta_sum": short, "checksum": crc32(short)})
    with pytest.raises(ValidationError, match="slot_count"):
        WeightsMsg(**{**w.model_dump(), "slot_count": 0})


def test_target_carries_contributors() -> None:
    t = examples()["target"]
    assert isinstance(t, TargetMsg) and t.contributors == ["host-1", "host-2"]
    with pytest.raises(ValidationError):
        TargetMsg(**{**t.model_dump(), "contributors": ["a/b"]})


def test_sample_reply_status_rules() -> None:
    SampleReply(**HEADER, team="0", status="not_yet", reason="below_min_size", size=3)
    SampleReply(**HEADER, team="0", status="not_yet", reason="rate_limited")
    with pytest.raises(ValidationError, match="not_yet needs"):
        SampleReply(**HEADER, team="0", status="not_yet")
    with pytest.raises(ValidationError, match="ok needs"):
        SampleReply(**HEADER, team="0", status="ok")
    with pytest.raises(ValidationError):
        SampleReply(**HEADER, team="0", status="not_yet", reason="bored")  # type: ignore[arg-type]


def test_every_message_kind_is_distinct() -> None:
    kinds = [m.KIND for m in MESSAGES.values()]
    assert len(set(kinds)) == len(kinds) and all(kinds)
    assert all(issubclass(m, Message) for m in MESSAGES.values())
    assert {k for k, m in MESSAGES.items() if m.BLOCK} == {"transitions", "weights", "target"}
