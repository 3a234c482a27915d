"""Exploration schedules."""

from __future__ import annotations


def linear_epsilon(episode: int, start: float, end: float, decay_episodes: int) -> float:
    """ε for `episode` (0-based): linear from `start` to `end` over `decay_episodes`, then `end`."""
    if decay_episodes <= 0:
        return float(end)
    frac = min(max(episode, 0) / decay_episodes, 1.0)
    return float(start + (end - start) * frac)


def linear_lr(updates: int, start: float, end: float | None, decay_updates: int) -> float:
    """Learning rate after `updates` steps: linear from start to end, then flat (None = start)."""
    if end is None:
        return start
    frac = min(max(updates, 0) / max(decay_updates, 1), 1.0)
    return start + frac * (end - start)
