"""scripts/publish_results.py: RESULTS.md and the images it links, nothing else, links rewritten."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "publish_results.py"


def publish(src: Path, dst: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), str(src), str(dst)],
                          capture_output=True, text=True, timeout=60)


def test_copies_what_results_links_and_rewrites_run_links(tmp_path: Path) -> None:
    src, dst = tmp_path / "repro", tmp_path / "docs"
    (src / "runs" / "a-k5").mkdir(parents=True)
    (src / "fig4.png").write_bytes(b"png4")
    (src / "runs" / "a-k5" / "x150.gif").write_bytes(b"gif")
    (src / "runs" / "a-k5" / "ckpt.pt").write_bytes(b"x" * 1000)  # not linked: stays behind
    (src / "RESULTS.md").write_text("![Fig. 4](fig4.png)\nGIFs: [a](runs/a-k5/x150.gif)\n")
    done = publish(src, dst)
    assert done.returncode == 0, done.stderr
    assert (dst / "RESULTS.md").read_text() == (
        "![Fig. 4](fig4.png)\nGIFs: [a](gifs/a-k5-x150.gif)\n")
    assert (dst / "gifs" / "a-k5-x150.gif").read_bytes() == b"gif"
    assert (dst / "fig4.png").read_bytes() == b"png4"
    assert sorted(p.name for p in dst.rglob("*") if p.is_file()) == [
        "RESULTS.md", "a-k5-x150.gif", "fig4.png"]


def test_a_missing_image_or_results_is_a_clear_error(tmp_path: Path) -> None:
    src = tmp_path / "repro"
    src.mkdir()
    none = publish(src, tmp_path / "out")
    assert none.returncode == 2 and "no RESULTS.md" in none.stderr
    (src / "RESULTS.md").write_text("![f](fig9.png)\n")
    missing = publish(src, tmp_path / "out")
    assert missing.returncode == 2 and "fig9.png" in missing.stderr
    assert not (tmp_path / "out" / "RESULTS.md").exists()  # nothing half-written
