"""Small valid messages of every kind, for tests, the decoder's self-check and benchmarks."""

from __future__ import annotations

import numpy as np

from mapf.learn.inputs import pack_spatial, packed_nbytes
from mapf.wire.arrays import crc32
from mapf.wire.messages import (
    ActMsg,
    CtlMsg,
    FrameMsg,
    Message,
    MetricsMsg,
    ObsMsg,
    PackedArrays,
    ReplayInfo,
    SampleReply,
    TargetMsg,
    TransitionsMsg,
    WeightsMsg,
    WireSpec,
)
from mapf.wire.seq import Stamp
from mapf.world.grid import N_ACTIONS, N_FEATURES

SPATIAL = (2, 3, 9, 9)  # k = 4, one team
HEADER = Stamp(producer="host-1", epoch=1, seq=0)


def _pack(bits: np.ndarray) -> np.ndarray:
    # pack_spatial cannot reshape an empty batch (reshape(0, -1) is ambiguous).
    if bits.shape[0] == 0:
        return np.zeros((0, packed_nbytes(bits.shape[1:])), np.uint8)
    return pack_spatial(bits)


def packed_arrays(
    n: int, spatial_shape: tuple[int, ...] = SPATIAL, seed: int = 0
) -> PackedArrays:
    """n random transitions, s and s′ bit-packed."""
    rng = np.random.default_rng(seed)
    return PackedArrays(
        spatial=_pack(rng.random((n, *spatial_shape)) < 0.2),
        features=rng.random((n, N_FEATURES), dtype=np.float32),
        actions=rng.integers(0, N_ACTIONS, n),
        rewards=rng.normal(size=n).astype(np.float32),
        next_spatial=_pack(rng.random((n, *spatial_shape)) < 0.2),
        next_features=rng.random((n, N_FEATURES), dtype=np.float32),
        dones=rng.random(n) < 0.1,
    )


def transitions(
    n: int = 128, spatial_shape: tuple[int, ...] = SPATIAL, seq: int = 0
) -> TransitionsMsg:
    return TransitionsMsg(
        **Stamp(producer="host-1", epoch=1, seq=seq), team="0", env="env-1", episode=3, step=7,
        global_step=1234,
        spatial_shape=spatial_shape, batch=packed_arrays(n, spatial_shape, seed=seq),
    )


def weights(spec: WireSpec | None = None, seed: int = 0) -> WeightsMsg:
    spec = spec or WireSpec(obs_dim=12, n_actions=N_ACTIONS, hidden=(8, 8))
    theta = np.random.default_rng(seed).normal(size=spec.n_params).astype(np.float32)
    return WeightsMsg(
        **HEADER, team="0", round=4, slot_count=3, theta_sum=theta, spec=spec,
        checksum=crc32(theta),
    )


def examples(n: int = 4) -> dict[str, Message]:
    """One valid message per kind, keyed by KIND (small: n bodies/transitions)."""
    rng = np.random.default_rng(1)
    spec = WireSpec(obs_dim=12, n_actions=N_ACTIONS, hidden=(8, 8))
    theta = rng.normal(size=spec.n_params).astype(np.float32)
    obs = ObsMsg(
        **HEADER, run="r", env="env-1", episode=3, step=7, global_step=1234, epsilon=0.25,
        body_ids=np.arange(n, dtype=np.int64), slots=np.arange(n, dtype=np.int64) % 2,
        obs=pack_spatial(rng.random((n, *SPATIAL)) < 0.2), spatial_shape=SPATIAL,
        features=rng.random((n, N_FEATURES), dtype=np.float32),
        rewards=np.full(n, -0.05, np.float32), dones=np.zeros(n, bool), episode_done=False,
    )
    msgs: list[Message] = [
        obs,
        ActMsg(**HEADER, env="env-1", episode=3, step=7, body_ids=np.arange(n, dtype=np.int64),
               actions=rng.integers(0, N_ACTIONS, n).astype(np.int8)),
        transitions(n),
        SampleReply(**HEADER, team="0", status="ok", size=1000, spatial_shape=SPATIAL,
                    batch=packed_arrays(n)),
        ReplayInfo(**HEADER, team="0", size=10, capacity=100, inserts=10, samples=5,
                   samples_per_insert=0.5, min_size_to_sample=4, spatial_shape=SPATIAL,
                   n_features=N_FEATURES),
        weights(spec),
        TargetMsg(**HEADER, team="0", version=4, theta=theta, spec=spec, checksum=crc32(theta),
                  contributors=["host-1", "host-2"], slot_count=6),
        MetricsMsg(**HEADER, service="env_worker", id="host-1",
                   counters={"steps": 10, "fps": 12.5},
                   episode_result={"completion": 0.9, "success": True, "pattern": "X"}),
        CtlMsg(**HEADER, verb="checkpoint", reason="operator"),
        FrameMsg(**HEADER, env="env-1", team="0", episode=3, step=7, global_step=1234,
                 epsilon=0.25, completion=0.5, height=4, width=5,
                 goals=np.packbits(np.arange(20) % 3 == 0), covered=np.packbits(np.zeros(20, bool)),
                 obstacles=np.packbits(np.zeros(20, bool)), agents=np.arange(0, 18, 2),
                 committed=np.packbits(np.arange(9) % 4 == 0)),
    ]
    return {m.KIND: m for m in msgs}
