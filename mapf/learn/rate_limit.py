"""Reverb's samples-per-insert rate limiter as pure predicates over a replay table's counters."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SampleToInsertRatio:
    """Reverb's SampleToInsertRatio, as pure predicates over a table's counters.

    diff = inserts·SPI − samples. Sampling n needs size ≥ min_size_to_sample and
    diff − n ≥ min_diff; inserting n is free while size + n ≤ min_size_to_sample, then needs
    (inserts + n)·SPI − samples ≤ max_diff, with min/max_diff = SPI·min_size ∓ error_buffer.
    Nothing blocks here: callers (a service) answer "not yet". Batched calls need
    error_buffer ≳ the larger of sample batch and SPI × insert batch, or they never fit.
    """

    samples_per_insert: float
    min_size_to_sample: int
    error_buffer: float

    def __post_init__(self) -> None:
        if self.samples_per_insert <= 0:
            raise ValueError(f"samples_per_insert must be > 0, got {self.samples_per_insert}")
        if self.min_size_to_sample < 1:
            raise ValueError(f"min_size_to_sample must be >= 1, got {self.min_size_to_sample}")
        if self.error_buffer < max(1.0, self.samples_per_insert):
            # Reverb's own check: a narrower window can block inserts and samples for good.
            raise ValueError(
                f"error_buffer ({self.error_buffer}) must be >= max(1, samples_per_insert)"
            )

    @property
    def min_diff(self) -> float:
        return self.samples_per_insert * self.min_size_to_sample - self.error_buffer

    @property
    def max_diff(self) -> float:
        return self.samples_per_insert * self.min_size_to_sample + self.error_buffer

    def can_sample(self, n: int, *, size: int, inserts: int, samples: int) -> bool:
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        if size < self.min_size_to_sample:
            return False
        return inserts * self.samples_per_insert - samples - n >= self.min_diff

    def can_insert(self, n: int, *, size: int, inserts: int, samples: int) -> bool:
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        if size + n <= self.min_size_to_sample:  # until the min size is reached inserts are free
            return True
        return (inserts + n) * self.samples_per_insert - samples <= self.max_diff

    def to_dict(self) -> dict[str, float]:
        return {
            "samples_per_insert": self.samples_per_insert,
            "min_size_to_sample": self.min_size_to_sample,
            "error_buffer": self.error_buffer,
        }
