"""World throughput: vectorised GridWorld step+observe against a naive per-agent loop, one core."""

from __future__ import annotations

import os
import statistics
import time
from typing import Any

import numpy as np

from mapf.world.grid import (
    ACTION_DELTAS,
    N_ACTIONS,
    N_FEATURES,
    CommitRule,
    GridWorld,
    WorldConfig,
)


def random_goals(rng: np.random.Generator, size: int, n: int) -> np.ndarray:
    """bool (size, size) with `n` goal cells scattered uniformly."""
    mask = np.zeros(size * size, dtype=bool)
    mask[rng.choice(size * size, size=n, replace=False)] = True
    return mask.reshape(size, size)


class NaiveWorld:
    """The baseline: the same single-team rules written the straightforward way, agent by agent
    (Python loops over agents, numpy slices per agent's window)."""

    def __init__(self, goals: np.ndarray, k: int, positions: np.ndarray, seed: int) -> None:
        self.k, self.h, self.w = k, goals.shape[0], goals.shape[1]
        self.goals = goals.copy()
        self.pos: list[tuple[int, int]] = [(int(r), int(c)) for r, c in positions]
        self.committed = [False] * len(self.pos)
        self.last_action = [0] * len(self.pos)
        self.last_reward = [0.0] * len(self.pos)
        self.rng = np.random.default_rng(seed)
        self.prev = self._frames()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.pos)
        occupant = {p: i for i, p in enumerate(self.pos)}
        target: list[tuple[int, int]] = []
        for i in range(n):
            a = 0 if self.committed[i] else int(actions[i])
            r, c = self.pos[i][0] + ACTION_DELTAS[a][0], self.pos[i][1] + ACTION_DELTAS[a][1]
            inside = 0 <= r < self.h and 0 <= c < self.w
            target.append((int(r), int(c)) if inside else self.pos[i])
            self.last_action[i] = a
        moving = [target[i] != self.pos[i] for i in range(n)]
        claims: dict[tuple[int, int], list[int]] = {}
        for i in range(n):
            if moving[i]:
                claims.setdefault(target[i], []).append(i)
        for group in claims.values():
            if len(group) > 1:
                winner = group[int(self.rng.integers(len(group)))]
                for i in group:
                    moving[i] = i == winner
        for i in range(n):
            j = occupant.get(target[i])
            if moving[i] and j is not None and moving[j] and target[j] == self.pos[i]:
                moving[i] = moving[j] = False
        changed = True
        while changed:
            changed = False
            for i in range(n):
                j = occupant.get(target[i])
                if moving[i] and j is not None and not moving[j]:
                    moving[i], changed = False, True
        for i in range(n):
            if moving[i]:
                self.pos[i] = target[i]
            reward = 0.0 if self.committed[i] else -0.05
            if not self.committed[i] and self.goals[self.pos[i]]:
                self.goals[self.pos[i]] = False
                self.committed[i], reward = True, 10.0
            self.last_reward[i] = reward
        cur = self._frames()
        spatial = np.stack([self.prev, cur], axis=1)
        self.prev = cur
        return spatial, self._features(cur)

    def _frames(self) -> np.ndarray:
        k, v = self.k, 2 * self.k + 1
        planes = np.zeros((3, self.h + 2 * k, self.w + 2 * k), dtype=bool)
        planes[0] = True
        planes[0, k : k + self.h, k : k + self.w] = False
        planes[2, k : k + self.h, k : k + self.w] = self.goals
        for r, c in self.pos:
            planes[1, r + k, c + k] = True
        out = np.zeros((len(self.pos), 3, v, v), dtype=bool)
        for i, (r, c) in enumerate(self.pos):
            out[i] = planes[:, r : r + v, c : c + v]
        return out

    def _features(self, cur: np.ndarray) -> np.ndarray:
        feats = np.zeros((len(self.pos), N_FEATURES), dtype=np.float32)
        for i, (r, c) in enumerate(self.pos):
            feats[i, self.last_action[i]] = 1.0
            feats[i, 5] = self.last_reward[i]
            feats[i, 6] = r / max(self.h - 1, 1)
            feats[i, 7] = c / max(self.w - 1, 1)
            feats[i, 8] = cur[i, 2].sum() / cur[i, 2].size
        return feats


def _our_rate(world: GridWorld, goals: np.ndarray, positions: np.ndarray,
              actions: np.ndarray) -> float:
    """Agent-steps/s of one reset + len(actions) steps of `world`."""
    world.reset(goals, positions=positions)
    t0 = time.perf_counter()
    for a in actions:
        world.step(a)
    return actions.size / (time.perf_counter() - t0)


def pin_to_one_core() -> int:
    """Pin this process to the last CPU it may use (both worlds then share that core)."""
    core = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def run(
    size: int = 150,
    agents: int = 550,
    k: int = 6,
    steps: int = 200,
    seed: int = 0,
    repeats: int = 5,
    baseline_steps: int = 3,
    commit_on: CommitRule = "stay",
    against: str = "naive",
) -> dict[str, Any]:
    """Step+observe throughput of GridWorld on `steps` random-action steps and its `ratio` to a
    baseline in the same run: the naive loop (`baseline_steps` steps), or MAgent2's C++
    gridworld alternating with ours pair by pair on one pinned core (`repeats` pairs)."""
    rng = np.random.default_rng(seed)
    goals = random_goals(rng, size, agents)
    positions = np.stack(np.divmod(rng.choice(size * size, agents, replace=False), size), 1)
    actions = rng.integers(0, N_ACTIONS, size=(steps, agents))
    world = GridWorld(WorldConfig(k=k, max_steps=steps + 1, commit_on=commit_on), seed=seed)
    head = {"size": size, "agents": agents, "k": k, "steps": steps, "commit_on": commit_on,
            "against": against}
    if against == "magent2":
        return {**head, **_against_magent2(world, goals, positions, actions, repeats, seed)}
    if against != "naive":
        raise ValueError(f"against must be 'naive' or 'magent2', got {against!r}")
    _our_rate(world, goals, positions, actions[:10])  # warm-up: caches, allocator
    rates = [_our_rate(world, goals, positions, actions) for _ in range(repeats)]
    rate = statistics.median(rates)
    world.reset(goals, positions=positions)
    naive = NaiveWorld(goals, k, world.positions, seed)
    t0 = time.perf_counter()
    for a in actions[:baseline_steps]:
        naive.step(a)
    naive_rate = agents * baseline_steps / (time.perf_counter() - t0)
    return {
        **head,
        "repeats": repeats,
        "agent_steps_per_s": rate,
        "step_ms": 1e3 * agents / rate,
        "runs_agent_steps_per_s": rates,
        "baseline_agent_steps_per_s": naive_rate,
        "baseline_step_ms": 1e3 * agents / naive_rate,
        "ratio": rate / naive_rate,
    }


def _against_magent2(world: GridWorld, goals: np.ndarray, positions: np.ndarray,
                     actions: np.ndarray, pairs: int, seed: int) -> dict[str, Any]:
    """`pairs` alternating runs (who goes first alternates too); ratio = median of ours/theirs."""
    from mapf.bench.magent2_world import MAgentWorld, magent2_rate

    core = pin_to_one_core()
    theirs = MAgentWorld(goals.shape[0], world.config.k, positions, seed)
    their_actions = actions.astype(np.int32)
    _our_rate(world, goals, positions, actions[:10])  # warm-up both: caches, allocator
    magent2_rate(theirs, their_actions[:10])
    ours_rates: list[float] = []
    their_rates: list[float] = []
    for pair in range(pairs):
        runs = [lambda: ours_rates.append(_our_rate(world, goals, positions, actions)),
                lambda: their_rates.append(magent2_rate(theirs, their_actions))]
        for measure in runs if pair % 2 == 0 else runs[::-1]:
            measure()
    ratios = [a / b for a, b in zip(ours_rates, their_rates, strict=True)]
    ours, their = statistics.median(ours_rates), statistics.median(their_rates)
    return {
        "pairs": pairs,
        "core": core,
        "agent_steps_per_s": ours,
        "step_ms": 1e3 * world.n_agents / ours,
        "magent2_agent_steps_per_s": their,
        "magent2_step_ms": 1e3 * world.n_agents / their,
        "ratios": ratios,
        "ratio": statistics.median(ratios),
    }
