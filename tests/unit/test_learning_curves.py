"""scripts/learning_curves.py: one PNG from run directories' metrics, clear errors otherwise."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "learning_curves.py"


def curves(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=120)


def fake_run(path: Path, episodes: int) -> Path:
    path.mkdir()
    lines = [{"episode": i, "completion": i / episodes, "wall_s": 6.0 * i, "env_steps": 100 * i}
             for i in range(1, episodes + 1)]
    lines.insert(3, {"env_steps": 300, "wall_s": 18.0, "zero_shot/x150/completion": 0.5})
    path.joinpath("metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    return path


def test_draws_every_run_into_one_png(tmp_path: Path) -> None:
    a, b = fake_run(tmp_path / "a", 80), fake_run(tmp_path / "b", 10)  # b: fewer than a window
    out = tmp_path / "curves.png"
    done = curves(str(out), f"before={a}", f"after={b}")
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_a_run_without_metrics_is_named(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    done = curves(str(tmp_path / "c.png"), f"x={tmp_path / 'empty'}")
    assert done.returncode == 2 and "no metrics.jsonl" in done.stderr
    assert not (tmp_path / "c.png").exists()
