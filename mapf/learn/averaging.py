"""Target-network averaging: θ⁻ as the slot-weighted mean of workers' partial parameter sums."""

from __future__ import annotations

from collections.abc import Sequence

import torch


def slot_weighted_mean(
    partial_sums: Sequence[torch.Tensor], slot_counts: Sequence[int]
) -> torch.Tensor:
    """θ⁻ = Σ_w sum_w / Σ_w count_w, where sum_w is worker w's Σθ over its count_w slots."""
    if len(partial_sums) == 0:
        raise ValueError("slot_weighted_mean: no partial sums given")
    if len(partial_sums) != len(slot_counts):
        raise ValueError(
            f"slot_weighted_mean: {len(partial_sums)} partial sums but {len(slot_counts)} counts"
        )
    first = partial_sums[0]
    for i, (s, c) in enumerate(zip(partial_sums, slot_counts, strict=True)):
        if s.ndim != 1 or s.shape != first.shape:
            raise ValueError(
                f"slot_weighted_mean: sum {i} has shape {tuple(s.shape)}, "
                f"expected a flat vector of shape {tuple(first.shape)}"
            )
        if int(c) != c or c < 0:
            raise ValueError(f"slot_weighted_mean: count {i} = {c!r} is not a non-negative int")
    total = sum(int(c) for c in slot_counts)
    if total == 0:
        raise ValueError("slot_weighted_mean: total slot count is 0")
    # Accumulate in float64: a team can have ~1000 slots and sums arrive from many workers.
    acc = torch.zeros(first.shape, dtype=torch.float64, device=first.device)
    for s, c in zip(partial_sums, slot_counts, strict=True):
        if c > 0:
            acc += s.to(device=first.device, dtype=torch.float64)
    return (acc / total).to(first.dtype)


class TailAverage:
    """θ̄: the running mean of the θ⁻ rounds offered to it (weight averaging along the run's
    tail, as in stochastic weight averaging); each θ⁻ version counts once."""

    def __init__(self) -> None:
        self._sum: torch.Tensor | None = None
        self.count = 0
        self.last_version = -1

    def add(self, flat: torch.Tensor, version: int) -> bool:
        """Add θ⁻ of `version` unless that version (or a newer one) is in already."""
        if version <= self.last_version:
            return False
        if self._sum is not None and self._sum.shape != flat.shape:
            raise ValueError(f"TailAverage: θ⁻ of shape {tuple(flat.shape)}, "
                             f"the average holds {tuple(self._sum.shape)}")
        # float64: hundreds of rounds of small differences must not round away.
        f = flat.detach().to("cpu", torch.float64)
        self._sum = f.clone() if self._sum is None else self._sum + f
        self.count += 1
        self.last_version = version
        return True

    def mean(self) -> torch.Tensor:
        if self._sum is None:
            raise ValueError("TailAverage: nothing averaged yet")
        return (self._sum / self.count).to(torch.float32)

    def restore(self, mean: torch.Tensor, count: int, last_version: int) -> None:
        """Continue an average written earlier (a resumed run)."""
        self._sum = mean.detach().to("cpu", torch.float64) * count
        self.count, self.last_version = int(count), int(last_version)
