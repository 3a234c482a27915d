"""Whole runs through the CLI: a seeded tiny training beats random walk; eval JSON; resume."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def mapf(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mapf.cli", *args], capture_output=True, text=True, cwd=ROOT,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "tiny"
    done = mapf("train", "--local", "--preset", "tiny", "--seed", "0", "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.slow
def test_tiny_training_writes_a_complete_run_dir(tiny_run: Path) -> None:
    for name in ("settings.json", "metrics.jsonl", "target.pt", "average.pt", "checkpoint/DONE",
                 "eval/summary.json", "eval/random_completion.png", "eval/x.gif",
                 "eval/x150_completion.png"):
        assert (tiny_run / name).exists(), name
    summary = json.loads((tiny_run / "eval" / "summary.json").read_text())
    for key in ("random/learned", "x/learned", "x150/learned", "x150/greedy"):
        assert 0.0 <= summary[key]["completion"] <= 1.0, key
    assert summary["x150/learned"]["agents"] == 550 and summary["x150/learned"]["size"] == 150
    assert summary["x150/learned"]["commit_on"] == "stay"
    lines = (tiny_run / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 120
    assert json.loads(lines[-1])["episode"] == 120
    assert list((tiny_run / "tb").glob("events.*")), "TensorBoard scalars missing"


@pytest.mark.slow
def test_tiny_training_beats_random_walk(tiny_run: Path, tmp_path: Path) -> None:
    scores = {}
    for policy in ("learned", "random"):
        out = tmp_path / f"{policy}.json"
        done = mapf("eval", str(tiny_run), "--policy", policy, "--episodes", "40", "--json",
                    str(out))
        assert done.returncode == 0, done.stderr
        scores[policy] = json.loads(out.read_text())
    assert set(scores["learned"]) >= {"completion", "success", "steps_to_85", "steps_to_100"}
    assert scores["learned"]["completion"] > scores["random"]["completion"] + 0.15


@pytest.mark.slow
def test_eval_any_shape_size_and_body_count(tiny_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.json"
    done = mapf("eval", str(tiny_run), "--shape", "x", "--size", "40", "--agents", "30",
                "--steps", "60", "--episodes", "1", "--json", str(out), "--gif",
                str(tmp_path / "x.gif"))
    assert done.returncode == 0, done.stderr
    summary = json.loads(out.read_text())
    assert summary["agents"] == 30 and summary["size"] == 40
    assert (tmp_path / "x.gif").stat().st_size > 0 and (tmp_path / "x.png").is_file()


@pytest.mark.slow
def test_suite_and_slots_policy(tiny_run: Path) -> None:
    done = mapf("suite", str(tiny_run), "--size", "30", "--steps", "40", "--shapes", "x,house",
                "--policies", "learned,slots,random,oracle", "--agents", "x=20")
    assert done.returncode == 0, done.stderr
    table = json.loads(done.stdout.strip().splitlines()[-1])["completion"]
    assert set(table) == {"x", "house"}
    assert set(table["x"]) == {"learned", "slots", "random", "oracle"}
    assert table["house"]["oracle"] >= table["house"]["random"]
    assert all(0.0 <= v <= 1.0 for row in table.values() for v in row.values())
    assert "÷oracle" in done.stdout and "oracle s85/s100" in done.stdout
    last = json.loads(done.stdout.strip().splitlines()[-1])
    assert last["commit_on"] == "stay" and "oracle_steps_to_100" in last["steps_to"]["x"]


@pytest.mark.slow
def test_zero_shot_probe_is_logged_during_training(tmp_path: Path) -> None:
    out = tmp_path / "probe"
    done = mapf("train", "--local", "--preset", "tiny", "--episodes", "40", "--no-eval",
                "--zero-shot-every", "0.02", "--out", str(out))
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    probes = [r for r in records if "zero_shot/x150/completion" in r]
    assert probes, "no zero-shot record in metrics.jsonl"
    assert all(0.0 <= r["zero_shot/x150/completion"] <= 1.0 for r in probes)
    assert [r["env_steps"] for r in probes] == sorted(r["env_steps"] for r in probes)
    assert "zero-shot x 150x150 (550 agents)" in done.stdout
    snapshot = out / probes[0]["snapshot"]
    assert snapshot.is_file()
    summary = tmp_path / "snap.json"
    done = mapf("eval", str(out), "--target", str(snapshot), "--shape", "x", "--episodes", "1",
                "--json", str(summary))
    assert done.returncode == 0, done.stderr
    assert 0.0 <= json.loads(summary.read_text())["completion"] <= 1.0


@pytest.mark.slow
def test_resume_continues_the_episode_count(tiny_run: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-r", str(tiny_run), str(copy)], check=True)
    settings = json.loads((copy / "settings.json").read_text())
    settings["config"]["episodes"] = 125
    (copy / "settings.json").write_text(json.dumps(settings))
    done = mapf("train", "--local", "--resume", str(copy), "--no-eval")
    assert done.returncode == 0, done.stderr
    assert "resumed" in done.stdout and "episode 120" in done.stdout
    last = json.loads((copy / "metrics.jsonl").read_text().splitlines()[-1])
    assert last["episode"] == 125


def test_bad_inputs_are_clear_errors(tmp_path: Path) -> None:
    cases = [
        (("train", "--local", "--preset", "huge"), "unknown preset"),
        (("train", "--local", "--set", "nonsense=1"), "--set"),
        (("train", "--local", "--set", "lr=-1"), "lr"),
        (("train", "--local", "--zero-shot-every", "-1"), "--zero-shot-every"),
        (("up", "--zero-shot-every", "soon"), "--zero-shot-every"),
        (("eval", "--policy", "learned", "--size", "20", "--k", "2"), "RUN_DIR"),
        (("eval", "--policy", "slots", "--size", "20", "--k", "2"), "RUN_DIR"),
        (("eval", "--policy", "greedy", "--shape", "blob", "--size", "20", "--k", "2"), "blob"),
        (("eval", str(tmp_path), "--policy", "greedy"), "not a run directory"),
        (("eval", "--policy", "random", "--pattern-file", str(tmp_path / "no.png"),
          "--size", "20", "--k", "2"), "no.png"),
    ]
    for args, needle in cases:
        done = mapf(*args, timeout=60)
        assert done.returncode == 2, (args, done.stdout, done.stderr)
        assert needle in done.stderr, (args, done.stderr)
        assert "Traceback" not in done.stderr


def test_bench_world_prints_json_last_line() -> None:
    done = mapf("bench", "world", "--size", "40", "--agents", "60", "--k", "3", "--steps", "20")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["agent_steps_per_s"] > 0 and result["ratio"] > 1


def test_eval_always_writes_a_completion_plot(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "mapf.cli", "eval", "--policy", "greedy", "--text", "HI",
         "--size", "24", "--k", "2", "--steps", "20", "--episodes", "1"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    plots = list(tmp_path.glob("eval-*.png"))
    assert len(plots) == 1 and plots[0].stat().st_size > 0
    assert json.loads(done.stdout.strip().splitlines()[-1])["pattern"] == "text:HI"
