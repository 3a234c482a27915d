"""Learning curves of training runs against minutes: training completion (moving mean), the
zero-shot `x` probes of θ⁻ (`--zero-shot-every`), env steps. One PNG.

    python scripts/learning_curves.py OUT.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]

A label starting with "before" is drawn dashed (the baseline of a comparison).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

WINDOW = 50  # episodes in the moving mean of training completion
PROBE = "zero_shot/x150/completion"


def rows(run: Path) -> list[dict[str, Any]]:
    with open(run / "metrics.jsonl") as f:
        return [json.loads(line) for line in f if line.strip()]


def plot(out: Path, runs: list[tuple[str, Path]]) -> None:
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for label, run in runs:
        metrics = rows(run)
        eps = [r for r in metrics if {"completion", "episode", "wall_s"} <= r.keys()]
        if not eps:
            raise SystemExit(f"{run}/metrics.jsonl has no episode rows")
        minutes = np.array([r["wall_s"] for r in eps]) / 60
        completion = np.array([r["completion"] for r in eps], dtype=float)
        w = min(WINDOW, len(eps))
        mean = np.convolve(completion, np.ones(w) / w, mode="valid")
        style = "--" if label.startswith("before") else "-"
        ax[0].plot(minutes[w - 1:], mean, style, label=label)
        probes = [r for r in metrics if PROBE in r]
        ax[1].plot([r["wall_s"] / 60 for r in probes], [r[PROBE] for r in probes], style,
                   marker="o", label=label)
        ax[2].plot(minutes, [r["env_steps"] / 1e3 for r in eps], style, label=label)
    ax[0].set(title=f"training completion ({WINDOW}-episode mean)", xlabel="minutes")
    ax[1].set(title="zero-shot x 150×150, θ⁻ probe (1 episode)", xlabel="minutes")
    ax[2].set(title="env steps (thousands)", xlabel="minutes")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=90)


def main(argv: list[str]) -> int:
    if len(argv) < 2 or any("=" not in a for a in argv[1:]):
        print(__doc__, file=sys.stderr)
        return 2
    runs = [(label, Path(d)) for label, d in (a.split("=", 1) for a in argv[1:])]
    for _, run in runs:
        if not (run / "metrics.jsonl").is_file():
            print(f"no metrics.jsonl in {run}", file=sys.stderr)
            return 2
    plot(Path(argv[0]), runs)
    print(f"wrote {argv[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
