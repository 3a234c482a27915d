"""Which slot of which agent worker drives each body, over one team or several."""

from __future__ import annotations

import numpy as np


def assign_bodies(
    n_bodies: int, workers: dict[str, int], offset: int = 0
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, owner, slot): body i is driven by slot slot[i] of worker names[owner[i]].

    Round-robin over the team's live slots, interleaved across workers ((w1,0), (w2,0),
    (w1,1), …) so every worker gets bodies even when bodies are fewer than slots; `offset`
    rotates the start so that over episodes every slot drives bodies.
    """
    names = sorted(workers)
    entries = [
        (i, s) for s in range(max(workers.values(), default=0))
        for i, w in enumerate(names) if s < workers[w]
    ]
    if not entries:
        raise ValueError("assign_bodies: no live slots")
    table = np.array(entries, dtype=np.int64)
    pick = (np.arange(n_bodies, dtype=np.int64) + offset) % len(entries)
    return names, table[pick, 0], table[pick, 1]


def assign_team_bodies(
    body_team: np.ndarray, by_team: list[dict[str, int]], offsets: list[int]
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """`assign_bodies` per team: team t's bodies (body_team == t) go only to by_team[t]'s
    workers, so one team's observations and transitions never reach another's workers."""
    names: list[str] = []
    owner = np.zeros(body_team.shape[0], dtype=np.int64)
    slots = np.zeros(body_team.shape[0], dtype=np.int64)
    for t, (workers, offset) in enumerate(zip(by_team, offsets, strict=True)):  # over teams
        bodies = np.flatnonzero(body_team == t)
        if bodies.size == 0:
            continue
        team_names, team_owner, team_slots = assign_bodies(bodies.size, workers, offset)
        owner[bodies] = team_owner + len(names)
        slots[bodies] = team_slots
        names += team_names
    return names, owner, slots
