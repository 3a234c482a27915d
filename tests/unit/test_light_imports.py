"""The env worker and the replay never import torch (each would pay ~2 s and ~220 MB for it)."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize("module", ["services.env_worker.service", "services.replay.service"])
def test_service_loads_without_torch(module: str) -> None:
    code = f"import sys, {module}; print([m for m in sys.modules if m.startswith('torch')][:3])"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]", f"{module} imported torch: {done.stdout.strip()}"
