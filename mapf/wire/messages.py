"""Versioned wire messages (DESIGN §2): pydantic models stamped with (producer, epoch, seq)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from mapf.wire.arrays import crc32
from mapf.wire.fields import (
    F32,
    I64,
    U8,
    Actions,
    Bools,
    Count,
    Dims,
    F32x2,
    Id,
    MiB,
    Name,
    PackedArrays,
    Positive,
    Scalar,
    Text,
    U8x2,
    WireModel,
    WireSpec,
    check_actions,
    check_packed,
    same_rows,
)

__all__ = [
    "MESSAGES", "ActMsg", "CtlMsg", "FrameMsg", "Message", "MetricsMsg", "ObsMsg", "PackedArrays",
    "ReplayInfo", "SampleReply", "TargetMsg", "TransitionsMsg", "WeightsMsg", "WireModel",
    "WireSpec",
]


class Message(WireModel):
    """Header of every message: version and the (producer, epoch, seq) stamp.

    `epoch` is the producer's incarnation (it changes on restart), `seq` counts its messages
    on one key from 0; a receiver counts loss as gaps in seq within one (producer, epoch).
    """

    KIND: ClassVar[str] = ""
    VERSIONS: ClassVar[tuple[int, ...]] = (1,)
    MAX_BYTES: ClassVar[int] = 1 * MiB
    BLOCK: ClassVar[bool] = False  # publish with CongestionControl.BLOCK (large payloads)
    # Lockstep traffic, published at a higher zenoh priority: a DROP put queued behind a
    # large BLOCK one (weights, θ⁻) waits 1 ms for room and is then dropped, costing the
    # env a whole action deadline. Each priority has its own queue on every hop.
    URGENT: ClassVar[bool] = False

    v: int = 1
    producer: Id
    epoch: Count
    seq: Count

    @model_validator(mode="after")
    def _version(self) -> Message:
        if self.v not in self.VERSIONS:
            raise ValueError(f"unknown version {self.v} of {self.KIND} (known: {self.VERSIONS})")
        return self


class ObsMsg(Message):
    """env → agent worker, per step: the worker's bodies, their views, and last step's outcome.

    `rewards`/`dones` are what the previous actions of the same bodies earned (zeros at
    step 0); `obs` holds each body's bit-packed (2, C, V, V) view (`pack_spatial`).
    """

    KIND: ClassVar[str] = "obs"
    URGENT: ClassVar[bool] = True
    MAX_BYTES: ClassVar[int] = 64 * MiB

    run: Id
    env: Id
    episode: Count
    step: Count
    global_step: Count
    epsilon: Annotated[float, Field(ge=0.0, le=1.0)]
    body_ids: I64
    slots: I64
    obs: U8x2
    spatial_shape: Dims
    features: F32x2
    rewards: F32
    dones: Bools
    episode_done: bool = False

    @model_validator(mode="after")
    def _shapes(self) -> ObsMsg:
        n = same_rows(
            "obs", body_ids=self.body_ids, slots=self.slots, obs=self.obs,
            features=self.features, rewards=self.rewards, dones=self.dones,
        )
        check_packed("obs", self.obs, self.spatial_shape)
        if n and int(self.slots.min()) < 0:
            raise ValueError("obs: slots must be >= 0")
        if n and int(self.body_ids.min()) < 0:  # they index the worker's per-body arrays
            raise ValueError("obs: body_ids must be >= 0")
        return self


class ActMsg(Message):
    """agent worker → env: the actions of its bodies for one step."""

    KIND: ClassVar[str] = "act"
    URGENT: ClassVar[bool] = True

    env: Id
    episode: Count
    step: Count
    body_ids: I64
    actions: Actions

    @model_validator(mode="after")
    def _shapes(self) -> ActMsg:
        same_rows("act", body_ids=self.body_ids, actions=self.actions)
        check_actions(self.actions)
        return self


class TransitionsMsg(Message):
    """agent worker → replay: one worker's transitions of one env step."""

    KIND: ClassVar[str] = "transitions"
    MAX_BYTES: ClassVar[int] = 256 * MiB
    BLOCK: ClassVar[bool] = True

    team: Id
    env: Id
    episode: Count
    step: Count
    global_step: Count
    spatial_shape: Dims
    batch: PackedArrays

    @model_validator(mode="after")
    def _shapes(self) -> TransitionsMsg:
        check_packed("transitions", self.batch.spatial, self.spatial_shape)
        return self


# The replay's default cap on n per sample query (MAPF_MAX_SAMPLE), and the most an agent
# worker asks for at once: the paper preset's 700 slots × 128 × 2 batches is 179 200, about
# 40 MB, well inside SampleReply.MAX_BYTES.
SAMPLE_MAX_N = 262_144


class SampleReply(Message):
    """replay → agent worker, answering `replay/<team>/sample?n=…`: a batch, or "not yet"."""

    KIND: ClassVar[str] = "sample_reply"
    MAX_BYTES: ClassVar[int] = 256 * MiB

    team: Id
    status: Literal["ok", "not_yet"]
    reason: Literal["below_min_size", "rate_limited"] | None = None
    detail: Text = ""
    size: Count = 0  # table size when answering
    spatial_shape: Dims | None = None
    batch: PackedArrays | None = None

    @model_validator(mode="after")
    def _status(self) -> SampleReply:
        if self.status == "ok":
            if self.batch is None or self.spatial_shape is None or self.reason is not None:
                raise ValueError("sample_reply: ok needs batch and spatial_shape, no reason")
            check_packed("sample_reply", self.batch.spatial, self.spatial_shape)
        elif self.batch is not None or self.reason is None:
            raise ValueError("sample_reply: not_yet needs a reason and no batch")
        return self


class ReplayInfo(Message):
    """replay → anyone, answering `replay/<team>/info`: table counters and health."""

    KIND: ClassVar[str] = "replay_info"

    team: Id
    size: Count
    capacity: Positive
    inserts: Count
    samples: Count
    samples_per_insert: float | None = None  # the limiter's target ratio; None = no limiter
    min_size_to_sample: Count = 0
    rejected: Count = 0  # malformed messages dropped
    seq_gaps: Count = 0  # transitions messages lost (gaps in seq)
    insert_refused: Count = 0  # inserts the rate limiter turned away
    spatial_shape: Dims
    n_features: Count


def _check_flat(what: str, flat: np.ndarray, spec: WireSpec, checksum: int) -> None:
    if flat.shape[0] != spec.n_params:
        raise ValueError(f"{what}: {flat.shape[0]} parameters, spec needs {spec.n_params}")
    if crc32(flat) != checksum:
        raise ValueError(f"{what}: checksum mismatch")


class WeightsMsg(Message):
    """agent worker → averager: Σθ over the worker's `slot_count` slots for round `round`."""

    KIND: ClassVar[str] = "weights"
    MAX_BYTES: ClassVar[int] = 1024 * MiB
    BLOCK: ClassVar[bool] = True

    team: Id
    round: Count
    slot_count: Positive
    theta_sum: F32
    spec: WireSpec
    checksum: Annotated[int, Field(ge=0, lt=2**32)]  # crc32(theta_sum); see arrays.crc32

    @model_validator(mode="after")
    def _flat(self) -> WeightsMsg:
        _check_flat("weights", self.theta_sum, self.spec, self.checksum)
        return self


class TargetMsg(Message):
    """averager → all: θ⁻ version `version`, the slot-weighted mean over `contributors`."""

    KIND: ClassVar[str] = "target"
    MAX_BYTES: ClassVar[int] = 1024 * MiB
    BLOCK: ClassVar[bool] = True

    team: Id
    version: Count
    theta: F32
    spec: WireSpec
    checksum: Annotated[int, Field(ge=0, lt=2**32)]
    contributors: Annotated[list[Id], Field(max_length=100_000)]
    slot_count: Positive

    @model_validator(mode="after")
    def _flat(self) -> TargetMsg:
        _check_flat("target", self.theta, self.spec, self.checksum)
        return self


class MetricsMsg(Message):
    """any service → monitors: counters, and an episode's result when one just ended."""

    KIND: ClassVar[str] = "metrics"

    service: Id
    id: Id
    counters: Annotated[dict[Name, int | float], Field(max_length=4096)]
    # The sender's team (MAPF_TEAM): how a multi-team env worker sorts its agent workers.
    # Optional, so a sender that predates it still decodes (it then serves team "0").
    team: Id | None = None
    episode_result: Annotated[dict[Name, Scalar], Field(max_length=4096)] | None = None


class CtlMsg(Message):
    """operator → all services of a run."""

    KIND: ClassVar[str] = "ctl"
    URGENT: ClassVar[bool] = True

    verb: Literal["stop", "checkpoint"]
    reason: Text = ""


MAX_FRAME_SIDE = 4096


def _bits(n: int) -> int:
    return (n + 7) // 8


class FrameMsg(Message):
    """env → viewers, a few times a second while one subscribes: the grid as bits.

    `goals`, `covered` and `obstacles` are `np.packbits` of the row-major (height, width)
    masks; `agents` the flat cell (row·width + col) of each body, `committed` their packed
    flags. 150×150 with 550 agents is ~11 kB.
    """

    KIND: ClassVar[str] = "frame"
    MAX_BYTES: ClassVar[int] = 16 * MiB

    env: Id
    team: Id
    episode: Count
    step: Count
    global_step: Count
    epsilon: Annotated[float, Field(ge=0.0, le=1.0)]
    completion: Annotated[float, Field(ge=0.0, le=1.0)]
    height: Annotated[int, Field(ge=1, le=MAX_FRAME_SIDE)]
    width: Annotated[int, Field(ge=1, le=MAX_FRAME_SIDE)]
    goals: U8
    covered: U8
    obstacles: U8
    agents: I64
    committed: U8

    @model_validator(mode="after")
    def _shapes(self) -> FrameMsg:
        cells = self.height * self.width
        for name in ("goals", "covered", "obstacles"):
            if getattr(self, name).shape[0] != _bits(cells):
                raise ValueError(f"frame: {name} must be {_bits(cells)} bytes for "
                                 f"{self.height}x{self.width}")
        n = int(self.agents.shape[0])
        if n > cells:
            raise ValueError(f"frame: {n} agents on {cells} cells")
        if n and not (int(self.agents.min()) >= 0 and int(self.agents.max()) < cells):
            raise ValueError("frame: agent cells must lie in [0, height·width)")
        if self.committed.shape[0] != _bits(n):
            raise ValueError(f"frame: committed must be {_bits(n)} bytes for {n} agents")
        return self


MESSAGES: dict[str, type[Message]] = {
    m.KIND: m
    for m in (ObsMsg, ActMsg, TransitionsMsg, SampleReply, ReplayInfo, WeightsMsg, TargetMsg,
              MetricsMsg, CtlMsg, FrameMsg)
}
