"""Unit-test fixtures shared by every module."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    # Tiny tensors gain nothing from threads, and on 2 shared cores an intra-op thread that
    # is descheduled stalls every GEMM by a scheduler quantum (~100x slower seen).
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
