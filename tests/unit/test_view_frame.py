"""The live view's frame codec: a world to FrameMsg and back, and what the edge rejects."""

from __future__ import annotations

import base64
from typing import Any

import numpy as np
import pytest

from mapf.learn.presets import get_preset
from mapf.learn.world_setup import reset_training_episode, world_config
from mapf.wire.codec import WireError, decode, encode
from mapf.wire.examples import HEADER, examples
from mapf.wire.frames import frame_json, pack_mask, unpack_mask, world_frame
from mapf.wire.keys import Keys
from mapf.wire.messages import FrameMsg
from mapf.world.grid import GridWorld


def _world(seed: int = 0) -> GridWorld:
    cfg = get_preset("tiny")
    world = GridWorld(world_config(cfg), seed=seed)
    reset_training_episode(world, cfg, np.random.default_rng(seed))
    world.step(np.random.default_rng(seed).integers(0, 5, world.n_agents))
    return world


def _bits(b64: str, n: int) -> np.ndarray:
    return unpack_mask(np.frombuffer(base64.b64decode(b64), np.uint8), n)


def test_masks_round_trip_for_any_length() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 7, 8, 9, 150 * 150):
        m = rng.random(n) < 0.3
        assert (unpack_mask(pack_mask(m), n) == m).all()


def test_a_world_frame_survives_the_wire_and_shows_the_world() -> None:
    world = _world()
    msg = world_frame(world, HEADER, env="e1", team="0", episode=3, global_step=99, epsilon=0.2)
    got = decode(FrameMsg, encode(msg))  # validated, as a viewer receives it
    page = frame_json(got)
    h, w = world.height, world.width
    assert (page["height"], page["width"], page["step"]) == (h, w, world.t)
    assert (_bits(page["goals"], h * w).reshape(h, w) == (world.goal_team >= 0)).all()
    assert (_bits(page["covered"], h * w).reshape(h, w) == world.covered).all()
    cells = np.array(page["agents"])
    assert (np.stack([cells // w, cells % w], 1) == world.positions).all()
    assert (_bits(page["committed"], world.n_agents) == world.committed).all()
    assert page["completion"] == pytest.approx(world.completion())


def test_a_150_grid_with_550_agents_is_small() -> None:
    goals = np.zeros(150 * 150, bool)
    goals[:600] = True
    msg = FrameMsg(**HEADER, env="e", team="0", episode=0, step=0, global_step=0, epsilon=0.5,
                   completion=0.0, height=150, width=150, goals=pack_mask(goals),
                   covered=pack_mask(np.zeros(22500, bool)),
                   obstacles=pack_mask(np.zeros(22500, bool)), agents=np.arange(550) * 40,
                   committed=pack_mask(np.zeros(550, bool)))
    assert len(encode(msg)) < 16_000


def _body(**change: Any) -> dict[str, Any]:
    return {**examples()["frame"].model_dump(), **change}


@pytest.mark.parametrize("change", [
    {"goals": np.zeros(2, np.uint8)},  # 4×5 needs 3 bytes
    {"covered": np.zeros(4, np.uint8)},
    {"agents": np.array([0, 20])},  # cell 20 is off a 4×5 grid
    {"agents": np.array([-1, 3])},
    {"committed": np.zeros(3, np.uint8)},  # 9 agents: 2 bytes
    {"height": 0}, {"width": 5000}, {"epsilon": 1.5}, {"completion": -0.1},
    {"agents": np.arange(21), "committed": np.zeros(3, np.uint8)},  # more agents than cells
])
def test_the_edge_rejects_inconsistent_frames(change: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        FrameMsg(**_body(**change))


def test_garbage_on_the_frame_key_is_a_wire_error() -> None:
    with pytest.raises(WireError):
        decode(FrameMsg, b"\x93garbage")
    with pytest.raises(WireError):
        decode(FrameMsg, encode(examples()["metrics"]))  # another kind


def test_frame_keys() -> None:
    k = Keys("r1")
    assert k.frame("e1") == "mapf/r1/env/e1/frame"
    assert k.parse(k.frame("e1")).kind == "frame"  # type: ignore[union-attr]
    import zenoh

    assert zenoh.KeyExpr(k.all_frames()).intersects(zenoh.KeyExpr(k.frame("e2")))
    assert not zenoh.KeyExpr(k.obs_for_worker("w")).intersects(zenoh.KeyExpr(k.frame("w")))
