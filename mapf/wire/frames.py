"""The live view's frame: a world state to a compact FrameMsg, and a FrameMsg to the page's JSON."""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

from mapf.wire.messages import FrameMsg
from mapf.wire.seq import Stamp
from mapf.world.grid import GridWorld


def pack_mask(mask: np.ndarray) -> np.ndarray:
    """Row-major bits of a bool array, most significant bit first (np.packbits)."""
    return np.packbits(np.asarray(mask, dtype=bool).reshape(-1))


def unpack_mask(packed: np.ndarray, n: int) -> np.ndarray:
    """The first n bits of `pack_mask`'s output, as bools."""
    return np.unpackbits(packed, count=n).astype(bool)


def world_frame(
    world: GridWorld, stamp: Stamp, *, env: str, team: str, episode: int, global_step: int,
    epsilon: float,
) -> FrameMsg:
    """The world as it stands now; built unvalidated (receivers validate at their edge)."""
    h, w = world.height, world.width
    pos = world.positions.astype(np.int64, copy=False)
    return FrameMsg.trusted(
        **stamp, env=env, team=team, episode=episode, step=world.t,
        global_step=global_step, epsilon=float(epsilon),
        completion=float(min(max(world.completion(), 0.0), 1.0)), height=h, width=w,
        goals=pack_mask(world.goal_team >= 0), covered=pack_mask(world.covered),
        obstacles=pack_mask(world.obstacles),
        agents=pos[:, 0] * w + pos[:, 1], committed=pack_mask(world.committed),
    )


def frame_json(msg: FrameMsg) -> dict[str, Any]:
    """What the page draws: sizes, the masks as base64 bit strings, agent cells as numbers."""

    def b64(a: np.ndarray) -> str:
        return base64.b64encode(a.tobytes()).decode("ascii")

    return {
        "env": msg.env, "team": msg.team, "episode": msg.episode, "step": msg.step,
        "global_step": msg.global_step, "epsilon": msg.epsilon, "completion": msg.completion,
        "height": msg.height, "width": msg.width, "goals": b64(msg.goals),
        "covered": b64(msg.covered), "obstacles": b64(msg.obstacles),
        "agents": msg.agents.tolist(), "committed": b64(msg.committed),
    }
