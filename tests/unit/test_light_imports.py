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


@pytest.mark.parametrize("command", ["router", "view"])
def test_light_commands_load_without_torch(command: str) -> None:
    # `mapf router` restarts in chaos runs and under `--restart-failed`: it must not wait ~3 s
    # for torch, which only the training commands need.
    code = ("import sys; from mapf.cli import build_parser, _command_of; "
            f"build_parser(_command_of(['{command}', '--help'])); "
            "print([m for m in sys.modules if m.startswith('torch')][:3])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]", f"mapf {command} imported torch: {done.stdout.strip()}"
