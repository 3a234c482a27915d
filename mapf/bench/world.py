"""World throughput: vectorised GridWorld step+observe against a naive per-agent loop, one core."""

from __future__ import annotations

import json
import statistics
import sys
import time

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


def run(
    size: int = 150,
    agents: int = 550,
    k: int = 6,
    steps: int = 200,
    seed: int = 0,
    repeats: int = 5,
    baseline_steps: int = 3,
    commit_on: CommitRule = "stay",
) -> dict[str, float | int | str | list[float]]:
    """Step+observe throughput of GridWorld (median over `repeats` runs of `steps` random-action
    steps) and its ratio to NaiveWorld measured over `baseline_steps` steps in the same run."""
    rng = np.random.default_rng(seed)
    goals = random_goals(rng, size, agents)
    world = GridWorld(WorldConfig(k=k, max_steps=steps + 1, commit_on=commit_on), seed=seed)
    actions = rng.integers(0, N_ACTIONS, size=(steps, agents))
    world.reset(goals)
    for a in actions[: min(steps, 10)]:  # warm-up: caches, allocator
        world.step(a)
    rates: list[float] = []
    for _ in range(repeats):
        world.reset(goals)
        t0 = time.perf_counter()
        for a in actions:
            world.step(a)
        rates.append(agents * steps / (time.perf_counter() - t0))
    rate = statistics.median(rates)

    world.reset(goals)
    naive = NaiveWorld(goals, k, world.positions, seed)
    t0 = time.perf_counter()
    for a in actions[:baseline_steps]:
        naive.step(a)
    naive_rate = agents * baseline_steps / (time.perf_counter() - t0)
    return {
        "size": size,
        "agents": agents,
        "k": k,
        "steps": steps,
        "repeats": repeats,
        "commit_on": commit_on,
        "agent_steps_per_s": rate,
        "step_ms": 1e3 * agents / rate,
        "runs_agent_steps_per_s": rates,
        "baseline_agent_steps_per_s": naive_rate,
        "baseline_step_ms": 1e3 * agents / naive_rate,
        "ratio": rate / naive_rate,
    }


if __name__ == "__main__":
    pairs = [arg.split("=", 1) for arg in sys.argv[1:]]
    kwargs: dict = {key: (val if key == "commit_on" else int(val)) for key, val in pairs}
    print(json.dumps(run(**kwargs), indent=1))
