"""PettingZoo ParallelEnv adapter over GridWorld: flat float32 observations, Discrete(5) actions."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mapf.world.grid import N_ACTIONS, STAY, GridWorld, Observation, WorldConfig, n_features
from mapf.world.render import render_frame

PatternFn = Callable[[np.random.Generator], np.ndarray]


def scattered_points(rng: np.random.Generator, size: int = 16, max_goals: int = 24) -> np.ndarray:
    """Default pattern: 4..max_goals random goal cells on a size x size grid (bool mask)."""
    n = int(rng.integers(4, max_goals + 1))
    mask = np.zeros(size * size, dtype=bool)
    mask[rng.choice(size * size, size=n, replace=False)] = True
    return mask.reshape(size, size)


def flat_observations(obs: Observation) -> np.ndarray:
    """float32 (n, D): each agent's two frames' bits flattened (C order), then its features."""
    n = obs.spatial.shape[0]
    bits = obs.spatial.reshape(n, -1)
    out = np.empty((n, bits.shape[1] + obs.features.shape[1]), dtype=np.float32)
    out[:, : bits.shape[1]] = bits
    out[:, bits.shape[1] :] = obs.features
    return out


class MapfParallelEnv(ParallelEnv[str, np.ndarray, int]):
    """Every agent acts at once; a committed agent leaves `agents` after its terminal step.

    Each `reset` draws a goal pattern from `pattern_fn` (numpy Generator -> bool or int team grid)
    and places one agent per goal unless `n_agents` says otherwise. Since the pattern decides the
    agent count, `possible_agents` is the current episode's agents ("agent_<i>", i = world index).
    Episodes end terminated when all goals are covered or all agents committed, truncated at
    `config.max_steps`.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "name": "mapf_v0"}

    def __init__(
        self,
        config: WorldConfig | None = None,
        pattern_fn: PatternFn | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        n_agents: int | Sequence[int] | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}")
        config = config if config is not None else WorldConfig()
        self.config = config
        self.pattern_fn: PatternFn = pattern_fn if pattern_fn is not None else scattered_points
        self.render_mode = render_mode
        self.n_agents = n_agents
        self.world = GridWorld(config)
        dim = self.world.obs_dim
        low = np.zeros(dim, dtype=np.float32)
        high = np.ones(dim, dtype=np.float32)
        reward_at = dim - n_features(config) + N_ACTIONS  # the last-reward feature
        low[reward_at] = min(0.0, -config.step_penalty, config.commit_reward)
        high[reward_at] = max(0.0, -config.step_penalty, config.commit_reward)
        self._obs_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self._obs_spaces: dict[str, spaces.Box] = {}
        self._act_spaces: dict[str, spaces.Discrete] = {}
        self._pattern_rng = np.random.default_rng()
        self._reseed(seed)
        self.agents: list[str] = []
        self.possible_agents: list[str] = []
        self.reset()  # possible_agents and the spaces exist from construction on

    def _reseed(self, seed: int | None) -> None:
        world_seq, pattern_seq = np.random.SeedSequence(seed).spawn(2)
        self.world.rng = np.random.default_rng(world_seq)
        self._pattern_rng = np.random.default_rng(pattern_seq)

    def observation_space(self, agent: str) -> spaces.Box:
        """The same Box object for every agent (flat bits in [0, 1], then the features)."""
        return self._obs_spaces.setdefault(agent, self._obs_space)

    def action_space(self, agent: str) -> spaces.Discrete:
        """One Discrete(5) per agent, cached so its seeding sticks."""
        if agent not in self._act_spaces:
            self._act_spaces[agent] = spaces.Discrete(N_ACTIONS)
        return self._act_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """New pattern and placement; `seed` reseeds pattern and world rng. `options` may hold
        "positions" (int (n, 2)) to place the agents instead of at random."""
        if seed is not None:
            self._reseed(seed)
        goals = self.pattern_fn(self._pattern_rng)
        positions = (options or {}).get("positions")
        obs = self.world.reset(goals, n_agents=self.n_agents, positions=positions)
        self.possible_agents = [f"agent_{i}" for i in range(self.world.n_agents)]
        self.agents = list(self.possible_agents)
        flat = flat_observations(obs)
        return (
            {a: flat[i] for i, a in enumerate(self.agents)},
            {a: {} for a in self.agents},
        )

    def step(self, actions: dict[str, int]) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Apply `actions` (missing live agents stay); returns dicts over the agents live before."""
        acts = np.full(self.world.n_agents, STAY, dtype=np.int64)
        for name, a in actions.items():
            acts[int(name.rsplit("_", 1)[1])] = int(a)
        result = self.world.step(acts)
        flat = flat_observations(result.obs)
        live = self.agents
        idx = [int(a.rsplit("_", 1)[1]) for a in live]
        over = result.done and not result.truncated  # goals all covered: everyone is finished
        obs = {a: flat[i] for a, i in zip(live, idx, strict=True)}
        rewards = {a: float(result.rewards[i]) for a, i in zip(live, idx, strict=True)}
        terminated = {
            a: bool(result.committed[i]) or over for a, i in zip(live, idx, strict=True)
        }
        truncated = {
            a: result.truncated and not terminated[a] for a, i in zip(live, idx, strict=True)
        }
        infos: dict[str, dict[str, Any]] = {a: {} for a in live}
        self.agents = [a for a in live if not (terminated[a] or truncated[a])]
        return obs, rewards, terminated, truncated, infos

    def render(self) -> str | np.ndarray | None:
        """ansi: one character per cell (# obstacle, digit = agent's team, * committed, o goal,
        + an uncommitted agent standing on an uncovered goal of its team). rgb_array: uint8
        (H·px, W·px, 3), the frame `mapf eval --gif` draws."""
        w = self.world
        if self.render_mode == "rgb_array":
            frame = render_frame(w.goal_team, w.covered, w.positions, w.teams, w.committed,
                                 w.obstacles)
            return np.asarray(frame, dtype=np.uint8)
        if self.render_mode != "ansi":
            return None
        grid = np.full((w.height, w.width), ".", dtype="<U1")
        grid[(w.goal_team >= 0) & ~w.covered] = "o"
        grid[w.obstacles] = "#"
        rows, cols = w.positions[:, 0], w.positions[:, 1]
        on_goal = (w.goal_team[rows, cols] == w.teams) & ~w.covered[rows, cols]
        agent = np.where(on_goal, "+", (w.teams % 10).astype(str))
        grid[rows, cols] = np.where(w.committed, "*", agent)
        return "\n".join("".join(row) for row in grid)

    def state(self) -> np.ndarray:
        """Global state: int8 (H, W) with -1 empty, team id of the agent on each cell otherwise."""
        w = self.world
        grid = np.full((w.height, w.width), -1, dtype=np.int8)
        grid[w.positions[:, 0], w.positions[:, 1]] = w.teams
        return grid

    def close(self) -> None:
        """Nothing to release."""


_WORLD_FIELDS = frozenset(WorldConfig.__dataclass_fields__)


def parallel_env(**kwargs: Any) -> MapfParallelEnv:
    """PettingZoo's factory convention: `parallel_env(k=5, max_steps=100, render_mode="ansi")`.

    WorldConfig fields (k, max_steps, commit_on, …) build the world; the rest (pattern_fn,
    seed, render_mode, n_agents, or a whole `config`) go to MapfParallelEnv."""
    world = {k: kwargs.pop(k) for k in list(kwargs) if k in _WORLD_FIELDS}
    if world:
        if "config" in kwargs:
            raise ValueError(f"give either config or WorldConfig fields, not both: {sorted(world)}")
        kwargs["config"] = WorldConfig(**world)
    return MapfParallelEnv(**kwargs)
