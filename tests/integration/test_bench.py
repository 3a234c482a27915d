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


def test_bench_world_against_magent2_alternates_pairs() -> None:
    pytest.importorskip("magent2")  # the `bench` extra; the test extra installs it
    r = bench("world", "--against", "magent2", "--size", "40", "--agents", "60", "--k", "3",
              "--steps", "20", "--repeats", "3")
    assert r["pairs"] == 3 and len(r["ratios"]) == 3
    assert r["agent_steps_per_s"] > 0 and r["magent2_agent_steps_per_s"] > 0
    assert r["ratio"] == sorted(r["ratios"])[1]  # the median pair, not a ratio of medians


def test_bench_world_without_magent2_says_skipped() -> None:
    code = ("import sys; sys.modules['magent2'] = None; from mapf.cli import main; "
            "sys.exit(main(['bench', 'world', '--against', 'magent2', '--size', '20', "
            "'--agents', '10', '--k', '2', '--steps', '5']))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "skipped" in done.stderr and "pip install" in done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1])["against"] == "magent2"


def test_bench_learner_counts_the_update_flops() -> None:
    r = bench("learner", "--preset", "tiny", "--updates", "3", "--repeats", "2", "--threads", "1")
    s, b = r["slots"], r["batch"]
    # Per layer: 3 forwards (online s, online s′, θ⁻ s′), a weight gradient, and an input
    # gradient on every layer but the first; 2 FLOPs per multiply-add.
    flops = sum(2 * s * b * i * o * (4 + (layer > 0)) for layer, (i, o) in enumerate(r["layers"]))
    assert r["gflop_per_update"] == pytest.approx(flops / 1e9)
    assert r["achieved_gflops"] == pytest.approx(flops / 1e9 / (r["update_ms"] / 1e3))
    assert len(r["ratios"]) == 2 and r["ratio"] == pytest.approx(sum(r["ratios"]) / 2)
    assert 0 < r["ratio"] < 1.5  # the update cannot beat its own GEMMs by much
    assert r["samples_per_s"] == pytest.approx(s * b / (r["update_ms"] / 1e3))
    # Each round's ratio splits into what per-slot weights cost the products and what the
    # rest of the update costs: folded ÷ per-slot GEMMs × per-slot GEMMs ÷ update.
    for ratio, per_slot, share in zip(r["ratios"], r["per_slot_shares"], r["gemm_shares"],
                                      strict=True):
        assert ratio == pytest.approx(per_slot * share)
    assert r["per_slot_gemm_ms"] > 0 and 0 < r["gemm_share"] < 1.5


def test_bench_scaling_writes_the_table_and_plot(tmp_path: Path) -> None:
    r = bench("scaling", "--preset", "tiny", "--quick", "--steps", "3", "--runner-sides", "10",
              "--runner-seconds", "1", "--threads", "1", "--out", str(tmp_path))
    full = json.loads((tmp_path / "scaling.json").read_text())
    assert [row["agents"] for row in full["by_agents"]] == [100, 200, 400]
    assert (tmp_path / "scaling.png").stat().st_size > 10_000
    assert "| 150 | 400 |" in (tmp_path / "scaling.md").read_text()
    from mapf.bench.scaling import log_slope

    xs = [row["agents"] for row in full["by_agents"]]
    assert r["slopes"]["world_ms"] == pytest.approx(
        log_slope(xs, [row["world_ms"] for row in full["by_agents"]]))
    assert full["runner"][0]["side"] == 10 and full["runner"][0]["env_steps_per_s"] > 0
