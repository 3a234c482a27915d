"""`mapf bench replay|averaging|e2e` run for real (small sizes) and print one JSON last line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str, timeout: float = 300) -> dict[str, Any]:
    done = subprocess.run([sys.executable, "-m", "mapf.cli", "bench", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def test_bench_replay_counts_every_transition() -> None:
    r = bench("replay", "--batch", "128", "--messages", "100", "--sample-n", "256",
              "--samples", "40", "--repeats", "1")
    assert r["lost"] == 0  # every published transition was inserted (BLOCK, no drops)
    assert r["inserted_per_s"] > 0 and r["sampled_per_s"] > 0
    assert r["insert_ratio"] == pytest.approx(r["inserted_per_s"] / r["baseline_inserted_per_s"],
                                              rel=0.01)
    assert r["ratio"] == min(r["insert_ratio"], r["sample_ratio"])


def test_bench_averaging_round_trips_every_worker() -> None:
    r = bench("averaging", "--preset", "tiny", "--workers", "3", "--slots", "8", "--rounds", "3")
    assert r["workers"] == 3 and r["slots"] == 8
    assert 0 < r["round_ms"] <= r["round_ms_max"]
    assert r["ratio"] == pytest.approx(r["round_ms"] / r["baseline_in_process_ms"], rel=0.05)


def test_bench_rejects_bad_arguments() -> None:
    done = subprocess.run([sys.executable, "-m", "mapf.cli", "bench", "averaging",
                           "--workers", "9", "--slots", "4"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2 and "--workers 9 exceeds --slots 4" in done.stderr


@pytest.mark.slow
def test_bench_e2e_compares_both_runners() -> None:
    r = bench("e2e", "--preset", "tiny", "--minutes", "0.3", timeout=400)
    assert r["env_steps_per_s"] > 0 and r["baseline_env_steps_per_s"] > 0
    assert 0 < r["update_fraction"] <= 1
    assert r["ratio"] == pytest.approx(r["env_steps_per_s"] / r["baseline_env_steps_per_s"],
                                       rel=0.01)
