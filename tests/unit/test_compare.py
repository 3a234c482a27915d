"""`mapf compare`: moving-mean completion of two runs at matched env steps."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mapf.cli import main
from mapf.commands.compare_cmd import compare


def write_run(path: Path, completions: list[float], steps_per_episode: int) -> Path:
    path.mkdir(parents=True)
    lines = [json.dumps({"episode": i + 1, "env_steps": (i + 1) * steps_per_episode,
                         "completion": c}) for i, c in enumerate(completions)]
    (path / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    return path


def test_compare_matches_env_steps_not_episodes(tmp_path: Path) -> None:
    # A: 100-step episodes at 0.5 then 0.9 from env step 5000; B: 50-step episodes, 0.8 after.
    a = write_run(tmp_path / "a", [0.5] * 50 + [0.9] * 50, 100)
    b = write_run(tmp_path / "b", [0.5] * 100 + [0.8] * 60, 50)
    r = compare(a, b, window=10, points=5)
    assert r["env_steps"] == 8000  # the furthest step both reached
    assert r["completion_a"] == pytest.approx(0.9) and r["completion_b"] == pytest.approx(0.8)
    assert r["final_diff"] == pytest.approx(-0.1)
    assert r["points"][0]["a"] == pytest.approx(0.5)


def test_compare_cli_errors_on_a_missing_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                             ) -> None:
    a = write_run(tmp_path / "a", [0.5] * 20, 100)
    assert main(["compare", str(a), str(tmp_path / "nope")]) == 2
    assert "no metrics.jsonl" in capsys.readouterr().err
