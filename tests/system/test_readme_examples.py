"""Every runnable `mapf …` example of the README (then of docs/usage.md), in order, with tiny
settings: the docs cannot drift from the CLI. Budgets and sizes are scaled down; everything
else runs as written."""

from __future__ import annotations

import re
import shlex
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mapf.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
MAPF = [sys.executable, "-m", "mapf.cli"]
FENCE = re.compile(r"^```(\w*)\s*$")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]

# Flag → value that keeps a tiny run tiny (sizes stay at least what their patterns need).
SCALED = {"--preset": "tiny", "--minutes": "0.15", "--steps": "20", "--episodes": "1",
          "--agents": "20", "--repeats": "1", "--workers": "2", "--slots": "8", "--rounds": "2"}
BENCH_EXTRA = {"world": ["--steps", "5"], "replay": ["--messages", "20", "--samples", "10"],
               "scaling": ["--quick", "--steps", "3", "--runner-seconds", "3"],
               "learner": ["--updates", "5", "--repeats", "1"]}


def readme_commands(text: str) -> list[list[str]]:
    """`mapf …` lines of the README's bash blocks (continuations joined, comments dropped)."""
    out: list[list[str]] = []
    lang: str | None = None
    pending = ""
    for line in text.splitlines():
        fence = FENCE.match(line.strip())
        if fence:
            lang = None if lang is not None else fence.group(1)
            continue
        if lang not in ("bash", "sh"):
            continue
        pending += line.rstrip().removesuffix("\\") + " "
        if line.rstrip().endswith("\\"):
            continue
        words = shlex.split(pending, comments=True)
        pending = ""
        if words and words[0] in ("mapf", ".venv/bin/mapf"):
            out.append(words[1:])
    return out


def scaled(args: list[str], evaluated: set[str] | None = None) -> list[str]:
    """The same command with tiny budgets: flag values from SCALED, grids of at most 32.

    `evaluated` holds the commands (train, up) whose final evaluation already ran once: later
    runs skip it (the same code, ~40 s of 150×150 episodes each), and it is updated here."""
    out = list(args)
    if evaluated is not None and out[0] in ("train", "up") and "--resume" not in out:
        if out[0] in evaluated and "--no-eval" not in out:
            out.append("--no-eval")
        evaluated.add(out[0])
    for i, word in enumerate(out[:-1]):
        if word in SCALED and not (word == "--agents" and "=" in out[i + 1]):
            out[i + 1] = SCALED[word]
        elif word == "--size":
            out[i + 1] = str(min(int(out[i + 1]), 32))
    if out[0] == "train" and "--minutes" not in out:
        out += ["--minutes", SCALED["--minutes"]]  # a run (or a resume) to its episode count
    if out[0] in ("train", "up") and "--zero-shot-every" not in out:
        out += ["--zero-shot-every", "0.05"]  # a probe, and a θ⁻ snapshot, within the run
    if out[0] == "train" and "--method" in out and "--no-eval" not in out:
        out += ["--no-eval"]  # the final evaluation is the plain runs' code; keep the test short
    if out[0] in ("eval", "suite") and "--episodes" not in out:
        out += ["--episodes", "1"]
    if out[0] == "suite":
        out += [] if "--size" in out else ["--size", "32"]
        out += [] if "--agents" in out else ["--agents", "x=40"]
    if out[0] == "bench":
        out += BENCH_EXTRA.get(out[1], [])
    return out


def existing_snapshot(args: list[str], cwd: Path) -> list[str]:
    """`--target RUN/snapshots/<name>`: the README names a 15-minute snapshot; use one the
    scaled-down run wrote."""
    if "--target" not in args:
        return args
    i = args.index("--target") + 1
    snaps = sorted((cwd / args[i]).parent.glob("target-*.pt"))
    assert snaps, f"no θ⁻ snapshot written beside {args[i]}"
    return [*args[:i], str(snaps[0]), *args[i + 1:]]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_router(args: list[str], cwd: Path) -> None:
    """`mapf router` serves until stopped: it must come up, then stop cleanly on SIGTERM."""
    args = [a if not a.startswith("tcp/") else f"tcp/127.0.0.1:{free_port()}" for a in args]
    proc = subprocess.Popen([*MAPF, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    first = proc.stdout.readline()  # printed once it listens (and handles SIGTERM)
    assert "listening on" in first, first + proc.communicate()[0]
    proc.terminate()
    assert proc.wait(timeout=30) == 0


def test_readme_examples_run(tmp_path: Path) -> None:
    commands = readme_commands((ROOT / "README.md").read_text())
    assert len(commands) >= 10, commands  # the tour is there
    # Then the full tour of docs/usage.md, less what the README already ran.
    commands += [c for c in readme_commands((ROOT / "docs" / "usage.md").read_text())
                 if c not in commands]
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    evaluated: set[str] = set()
    for args in commands:
        args = existing_snapshot(scaled(args, evaluated), tmp_path)
        if args[0] == "router":
            run_router(args, tmp_path)
            continue
        if args[0] == "reproduce":  # hours as written; tests/system/test_reproduce.py runs
            build_parser("reproduce").parse_args(args)  # the grid, here the flags are checked
            continue
        t0 = time.monotonic()
        r = subprocess.run([*MAPF, *args], cwd=tmp_path, capture_output=True, text=True,
                           timeout=600)
        assert r.returncode == 0, f"mapf {' '.join(args)}:\n{r.stderr[-3000:]}"
        print(f"{time.monotonic() - t0:6.1f} s  mapf {' '.join(args)}")
