"""argparse types for counts and budgets: a bad value stops the command while its arguments are
parsed (exit 2, the flag named), never a silent fall-back to a default."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["non_negative_int", "positive_float", "positive_int", "positive_int_list"]


def _number(kind: Callable[[str], float], what: str, text: str) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer ≥ 1 (grid sides, steps, episodes, agents, threads, …)."""
    value = int(_number(int, "an integer", text))
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def non_negative_int(text: str) -> int:
    """An integer ≥ 0 (seeds)."""
    value = int(_number(int, "an integer", text))
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {text}")
    return value


def positive_float(text: str) -> float:
    """A number > 0 (minutes of a budget)."""
    value = float(_number(float, "a number", text))
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be more than 0, got {text}")
    return value


def positive_int_list(text: str) -> list[int]:
    """Comma-separated integers ≥ 1 (grid sides), at least one."""
    values = [positive_int(part) for part in text.split(",") if part.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"need at least one integer, got {text!r}")
    return values
