"""Field types shared by the wire messages: ids, counts, shapes, arrays, batches, net specs."""

from __future__ import annotations

from typing import Annotated, Any, TypeVar, cast

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from mapf.learn.inputs import packed_nbytes
from mapf.learn.replay import PackedBatch
from mapf.wire.arrays import MAX_NDIM, ArraySpec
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
U8 = Annotated[np.ndarray, ArraySpec(("uint8",), 1)]
F32 = Annotated[np.ndarray, ArraySpec(("float32",), 1)]
F32x2 = Annotated[np.ndarray, ArraySpec(("float32",), 2)]
U8x2 = Annotated[np.ndarray, ArraySpec(("uint8",), 2)]
Bools = Annotated[np.ndarray, ArraySpec(("bool",), 1)]
Actions = Annotated[np.ndarray, ArraySpec(("int8", "int64"), 1)]


def same_rows(what: str, **arrays: np.ndarray) -> int:
    ns = {k: int(a.shape[0]) for k, a in arrays.items()}
    if len(set(ns.values())) > 1:
        raise ValueError(f"{what}: row counts differ: {ns}")
    return next(iter(ns.values()))


def check_packed(what: str, packed: np.ndarray, spatial_shape: tuple[int, ...]) -> None:
    nb = packed_nbytes(spatial_shape)
    if packed.shape[1] != nb:
        raise ValueError(
            f"{what}: packed rows are {packed.shape[1]} bytes, spatial shape "
            f"{list(spatial_shape)} needs {nb}"
        )


def check_actions(a: np.ndarray) -> None:
    if a.size and (int(a.min()) < 0 or int(a.max()) >= N_ACTIONS):
        raise ValueError(f"actions must be in [0, {N_ACTIONS}), got [{a.min()}, {a.max()}]")


W = TypeVar("W", bound="WireModel")


class WireModel(BaseModel):
    """Strict (no coercion: "3" is not 3), frozen, and no unknown fields."""

    model_config = ConfigDict(strict=True, frozen=True, extra="forbid")

    @classmethod
    def trusted(cls: type[W], **fields: Any) -> W:
        """Built without validation, for the hot path of a service that sends what it made.

        The arrays must already have the field's dtype (what validation would cast to):
        every receiver validates at its edge and rejects anything else. Validating our own
        freshly made messages cost ~30 µs each, several times per env step.
        """
        return cast(W, cls.model_construct(**fields))  # the pydantic plugin types it as the base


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
        same_rows(
            "batch", spatial=self.spatial, features=self.features, actions=self.actions,
            rewards=self.rewards, next_spatial=self.next_spatial,
            next_features=self.next_features, dones=self.dones,
        )
        if self.spatial.shape[1] != self.next_spatial.shape[1]:
            raise ValueError("batch: spatial and next_spatial widths differ")
        if self.features.shape[1] != self.next_features.shape[1]:
            raise ValueError("batch: features and next_features widths differ")
        check_actions(self.actions)
        return self

    @classmethod
    def of(cls, b: PackedBatch) -> PackedArrays:
        """The arrays of `b` (a ReplayTable's or our own: dtypes as the fields want)."""
        return cls.trusted(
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
