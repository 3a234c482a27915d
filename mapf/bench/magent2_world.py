"""MAgent2's C++ gridworld on our benchmark's map: the reference `mapf bench world --against`."""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

INSTALL_HINT = ("MAgent2 is not installed: `pip install -e '.[bench]'` (or `pip install magent2`) "
                "to compare against it")


def load_magent2() -> Any:
    """The magent2.gridworld module, with OpenMP held to one thread; ImportError with the hint."""
    # libgomp reads this once, when MAgent2's library loads: set it before the import.
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        from magent2 import gridworld
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return gridworld


class MAgentWorld:
    """One group of `len(positions)` agents on a `size` × `size` free map, view radius `k`.

    MAgent2 keeps a wall on its border, so its map is two cells wider and every position
    moves one cell in: the agents walk on the same 150 × 150 cells as ours. The view is
    MAgent2's CircleRange(k) over its (wall, agent, hp) channels, moves only (5 actions).
    """

    def __init__(self, size: int, k: int, positions: np.ndarray, seed: int) -> None:
        gw = load_magent2()
        cfg = gw.Config()
        cfg.set({"map_width": size + 2, "map_height": size + 2, "minimap_mode": False,
                 "embedding_size": 0, "seed": seed})
        kind = cfg.register_agent_type("agent", {
            "width": 1, "length": 1, "hp": 10, "speed": 1, "view_range": gw.CircleRange(k),
            "attack_range": gw.CircleRange(0), "step_reward": -0.05,
        })
        cfg.add_group(kind)
        self.env = gw.GridWorld(cfg, map_size=size + 2)
        self.handle = self.env.get_handles()[0]
        self.positions = [[int(c) + 1, int(r) + 1] for r, c in positions]  # MAgent2: (x, y)
        self.reset()
        if self.env.get_action_space(self.handle)[0] != 5:
            raise RuntimeError(f"MAgent2 gave {self.env.get_action_space(self.handle)} actions")

    def reset(self) -> None:
        self.env.reset()
        self.env.add_agents(self.handle, method="custom", pos=self.positions)
        added = self.env.get_num(self.handle)
        if added != len(self.positions):
            raise RuntimeError(f"MAgent2 placed {added} of {len(self.positions)} agents")

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step as an RL loop drives it: actions in, rewards and (view, features) out."""
        self.env.set_action(self.handle, actions)
        self.env.step()
        rewards = self.env.get_reward(self.handle)
        view, features = self.env.get_observation(self.handle)
        self.env.clear_dead()
        return view, features, rewards


def magent2_rate(world: MAgentWorld, actions: np.ndarray) -> float:
    """Agent-steps/s of one reset + len(actions) steps of `world` (int32 actions (T, n))."""
    world.reset()
    t0 = time.perf_counter()
    for a in actions:
        world.step(a)
    return actions.size / (time.perf_counter() - t0)
