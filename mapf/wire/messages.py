"""Versioned wire messages (DESIGN §2): pydantic models stamped with (producer, epoch, seq)."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from mapf.learn.inputs import packed_nbytes
from mapf.learn.replay import PackedBatch
from mapf.wire.arrays import MAX_NDIM, ArraySpec, crc32
from mapf.wire.keys import MAX_ID_LEN, check_id
from mapf.world.grid import N_ACTIONS

_U63 = 2**63 - 1
MiB = 1 << 20


def _as_tuple(v: object) -> object:
    return tuple(v) if isinstance(v, list) else v  # msgpack yields lists; models hold tuples


Id = Annotated[str, Field(max_length=MAX_ID_LEN), AfterValidator(check_id)]
Count = Annotated[int, Field(ge=0, le=_U63)]
Positive = Annotated[int, Field(ge=1, le=_U63)]
Dim = Annotated[int, Field(ge=1, le=1 << 24)]
Dims = Annotated[
    tuple[Dim, ...], BeforeValidator(_as_tuple), Field(min_length=1, max_length=MAX_NDIM)
]
Text = Annotated[str, Field(max_length=1024)]
Name = Annotated[str, Field(min_length=1, max_length=256)]
Scalar = int | float | str | bool | None

I64 = Annotated[np.ndarray, ArraySpec(("int64",), 1)]
F32 = Annotated[np.ndarray, ArraySpec(("float32",), 1)]
F32x2 = Annotated[np.ndarray, ArraySpec(("float32",), 2)]
U8x2 = Annotated[np.ndarray, ArraySpec(("uint8",), 2)]
Bools = Annotated[np.ndarray, ArraySpec(("bool",), 1)]
Actions = Annotated[np.ndarray, ArraySpec(("int8", "int64"), 1)]


def _same_rows(what: str, **arrays: np.ndarray) -> int:
    ns = {k: int(a.shape[0]) for k, a in arrays.items()}
    if len(set(ns.values())) > 1:
        raise ValueError(f"{what}: row counts differ: {ns}")
    return next(iter(ns.values()))


def _check_packed(what: str, packed: np.ndarray, spatial_shape: tuple[int, ...]) -> None:
    nb = packed_nbytes(spatial_shape)
    if packed.shape[1] != nb:
        raise ValueError(
            f"{what}: packed rows are {packed.shape[1]} bytes, spatial shape "
            f"{list(spatial_shape)} needs {nb}"
        )


def _check_actions(a: np.ndarray) -> None:
    if a.size and (int(a.min()) < 0 or int(a.max()) >= N_ACTIONS):
        raise ValueError(f"actions must be in [0, {N_ACTIONS}), got [{a.min()}, {a.max()}]")


class WireModel(BaseModel):
    """Strict (no coercion: "3" is not 3), frozen, and no unknown fields."""

    model_config = ConfigDict(strict=True, frozen=True, extra="forbid")


class Message(WireModel):
    """Header of every message: version and the (producer, epoch, seq) stamp.

    `epoch` is the producer's incarnation (it changes on restart), `seq` counts its messages
    on one key from 0; a receiver counts loss as gaps in seq within one (producer, epoch).
    """

    KIND: ClassVar[str] = ""
    VERSIONS: ClassVar[tuple[int, ...]] = (1,)
    MAX_BYTES: ClassVar[int] = 1 * MiB
    BLOCK: ClassVar[bool] = False  # publish with CongestionControl.BLOCK (large payloads)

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
        n = _same_rows(
            "obs", body_ids=self.body_ids, slots=self.slots, obs=self.obs,
            features=self.features, rewards=self.rewards, dones=self.dones,
        )
        _check_packed("obs", self.obs, self.spatial_shape)
        if n and int(self.slots.min()) < 0:
            raise ValueError("obs: slots must be >= 0")
        return self


class ActMsg(Message):
    """agent worker → env: the actions of its bodies for one step."""

    KIND: ClassVar[str] = "act"

    env: Id
    episode: Count
    step: Count
    body_ids: I64
    actions: Actions

    @model_validator(mode="after")
    def _shapes(self) -> ActMsg:
        _same_rows("act", body_ids=self.body_ids, actions=self.actions)
        _check_actions(self.actions)
        return self


class PackedArrays(WireModel):
    """The arrays of a `PackedBatch` (s and s′ bit-packed), checked for consistent rows."""

    spatial: U8x2
    features: F32x2
    actions: Actions
    rewards: F32
    next_spatial: U8x2
    next_features: F32x2
    dones: Bools

    @model_validator(mode="after")
    def _shapes(self) -> PackedArrays:
        _same_rows(
            "batch", spatial=self.spatial, features=self.features, actions=self.actions,
            rewards=self.rewards, next_spatial=self.next_spatial,
            next_features=self.next_features, dones=self.dones,
        )
        if self.spatial.shape[1] != self.next_spatial.shape[1]:
            raise ValueError("batch: spatial and next_spatial widths differ")
        if self.features.shape[1] != self.next_features.shape[1]:
            raise ValueError("batch: features and next_features widths differ")
        _check_actions(self.actions)
        return self

    @classmethod
    def of(cls, b: PackedBatch) -> PackedArrays:
        return cls(
            spatial=b.spatial, features=b.features, actions=b.actions, rewards=b.rewards,
            next_spatial=b.next_spatial, next_features=b.next_features, dones=b.dones,
        )

    def packed(self) -> PackedBatch:
        """A PackedBatch (int64 actions, as ReplayTable stores them) viewing these arrays."""
        return PackedBatch(
            spatial=self.spatial, features=self.features,
            actions=self.actions.astype(np.int64, copy=False), rewards=self.rewards,
            next_spatial=self.next_spatial, next_features=self.next_features, dones=self.dones,
        )

    def __len__(self) -> int:
        return int(self.actions.shape[0])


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
        _check_packed("transitions", self.batch.spatial, self.spatial_shape)
        return self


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
            _check_packed("sample_reply", self.batch.spatial, self.spatial_shape)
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


class WireSpec(WireModel):
    """Shape of a Q-network as the wire carries it (mirrors mapf.learn.ensemble.NetSpec)."""

    obs_dim: Positive
    n_actions: Positive
    hidden: Annotated[tuple[Dim, ...], BeforeValidator(_as_tuple), Field(max_length=32)]

    @property
    def n_params(self) -> int:
        dims = [self.obs_dim, *self.hidden, self.n_actions]
        return sum(i * o + o for i, o in zip(dims[:-1], dims[1:], strict=True))

    @classmethod
    def of(cls, spec: Any) -> WireSpec:
        """From a NetSpec (duck-typed, so this module never imports torch)."""
        return cls(obs_dim=spec.obs_dim, n_actions=spec.n_actions, hidden=tuple(spec.hidden))

    def netspec(self) -> Any:
        from mapf.learn.ensemble import NetSpec  # torch: only for callers that want it

        return NetSpec(obs_dim=self.obs_dim, n_actions=self.n_actions, hidden=self.hidden)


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
    episode_result: Annotated[dict[Name, Scalar], Field(max_length=4096)] | None = None


class CtlMsg(Message):
    """operator → all services of a run."""

    KIND: ClassVar[str] = "ctl"

    verb: Literal["stop", "checkpoint"]
    reason: Text = ""


MESSAGES: dict[str, type[Message]] = {
    m.KIND: m
    for m in (ObsMsg, ActMsg, TransitionsMsg, SampleReply, ReplayInfo, WeightsMsg, TargetMsg,
              MetricsMsg, CtlMsg)
}
