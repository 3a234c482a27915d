"""Acting and transition assembly: ε-greedy, and (s, a) held until (r, s′, done) arrive."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mapf.learn.replay import TransitionBatch

if TYPE_CHECKING:  # only a type here: the env worker imports this module and needs no torch
    import torch


def epsilon_greedy(q_values: torch.Tensor, eps: float, rng: np.random.Generator) -> np.ndarray:
    """Greedy actions from (N, A) Q-values, each replaced by a uniform one with chance ε."""
    n, n_actions = q_values.shape
    greedy = q_values.argmax(dim=1).cpu().numpy().astype(np.int64)
    if eps <= 0.0:
        return greedy
    explore = rng.random(n) < eps
    return np.where(explore, rng.integers(0, n_actions, size=n), greedy)


def isin_ids(ids: np.ndarray, among: np.ndarray) -> np.ndarray:
    """np.isin(ids, among) for small non-negative int ids, by a lookup table.

    Body ids index an episode's bodies, so a table of max+1 bools is small; np.isin sorts
    and costs ~14 µs on a dozen ids, where this costs ~2. Other ids fall back to np.isin.
    """
    if ids.size == 0 or among.size == 0:
        return np.zeros(ids.shape, dtype=bool)
    lo = min(int(ids.min()), int(among.min()))
    hi = max(int(ids.max()), int(among.max()))
    if lo < 0 or hi >= 1 << 24:
        return np.isin(ids, among)
    table = np.zeros(hi + 1, dtype=bool)
    table[among] = True
    return table[ids]


def round_robin_slots(n_bodies: int, n_slots: int) -> np.ndarray:
    """Body i is driven by slot i mod S (DESIGN §1: a slot may drive several bodies)."""
    return np.arange(n_bodies, dtype=np.int64) % n_slots


class PendingTransitions:
    """Keeps s and a of the bodies that acted; the next observation completes the transition."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.bodies = np.zeros(0, dtype=np.int64)
        self.spatial: np.ndarray | None = None
        self.features: np.ndarray | None = None
        self.actions = np.zeros(0, dtype=np.int64)

    def hold(
        self, bodies: np.ndarray, spatial: np.ndarray, features: np.ndarray, actions: np.ndarray
    ) -> None:
        """Remember what these bodies saw and did this step."""
        self.bodies, self.actions = bodies, actions
        self.spatial, self.features = spatial, features

    def complete(
        self,
        next_spatial: np.ndarray,
        next_features: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
    ) -> TransitionBatch | None:
        """Close the held transitions with arrays indexed by body (all bodies of the episode)."""
        if self.spatial is None or self.features is None or self.bodies.size == 0:
            return None
        b = self.bodies
        batch = TransitionBatch(
            spatial=self.spatial,
            features=self.features,
            actions=self.actions,
            rewards=rewards[b].astype(np.float32),
            next_spatial=next_spatial[b],
            next_features=next_features[b],
            dones=dones[b].astype(bool),
        )
        self.clear()
        return batch
