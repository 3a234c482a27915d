"""How benchmarks round what they print: significant digits, so small ratios stay checkable."""

from __future__ import annotations


def sig(x: float, digits: int = 4) -> float:
    """`x` to `digits` significant digits (0.03249 stays 0.03249; 3 decimals would give 0.032)."""
    return float(f"{x:.{digits}g}")
