"""The centralised baseline's convolution head: a 3×3 convolution over the view, in flat form."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

KERNEL = 3  # the paper's 3×3 kernel: undefined for a 3×3 view (k = 1)


@dataclass(frozen=True)
class ConvSpec:
    """A 3×3 valid convolution of `filters` maps over the first channels·side² inputs (the
    view's frames and channels), ReLU; the rest of the input (the features) passes by."""

    channels: int  # frames × channels per frame
    side: int  # the view's side 2k+1
    filters: int = 16

    def __post_init__(self) -> None:
        if self.side <= KERNEL:
            raise ValueError(f"a {KERNEL}x{KERNEL} convolution needs a view wider than "
                             f"{KERNEL} cells (k >= 2), got side {self.side}")
        if self.channels < 1 or self.filters < 1:
            raise ValueError(f"channels and filters must be >= 1: {self}")

    @property
    def in_size(self) -> int:
        """Inputs the convolution reads: the view's bits."""
        return self.channels * self.side * self.side

    @property
    def out_size(self) -> int:
        """Outputs it hands on: filters × (side − 2)²."""
        return self.filters * (self.side - KERNEL + 1) ** 2

    @property
    def n_params(self) -> int:
        return self.filters * self.channels * KERNEL * KERNEL + self.filters


def init_conv(spec: ConvSpec, gen: torch.Generator) -> torch.Tensor:
    """(n_params,) weights then bias ~ U(-1/√fan_in, 1/√fan_in), as nn.Conv2d's default."""
    fan_in = spec.channels * KERNEL * KERNEL
    bound = 1.0 / math.sqrt(fan_in)
    return torch.empty(spec.n_params).uniform_(-bound, bound, generator=gen)


def conv_head(params: torch.Tensor, spec: ConvSpec, x: torch.Tensor) -> torch.Tensor:
    """(B, D) -> (B, out_size + D − in_size): the convolved view (ReLU), then the features."""
    n_w = spec.filters * spec.channels * KERNEL * KERNEL
    weight = params[:n_w].view(spec.filters, spec.channels, KERNEL, KERNEL)
    view = x[:, : spec.in_size].reshape(-1, spec.channels, spec.side, spec.side)
    maps = torch.relu(F.conv2d(view, weight, params[n_w:]))
    return torch.cat([maps.flatten(1), x[:, spec.in_size :]], dim=1)
