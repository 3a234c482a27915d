"""Plot the zero-shot probe (`zero_shot/x150/completion`) of runs against minutes.

    .venv/bin/python scripts/plot_zero_shot.py OUT.png RUN_DIR [RUN_DIR ...]

Prints one line per run (minutes and completion at each probe) and writes one PNG.
"""

from __future__ import annotations

import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mapf.rundir import read_metrics

KEY = "zero_shot/x150/completion"


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    out, runs = Path(argv[0]), [Path(a) for a in argv[1:]]
    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for run in runs:
        probes = [r for r in read_metrics(run) if KEY in r]
        minutes = [r["wall_s"] / 60 for r in probes]
        values = [r[KEY] for r in probes]
        print(run.name, " ".join(f"{m:.1f}:{v:.3f}" for m, v in zip(minutes, values, strict=True)))
        ax.plot(minutes, values, marker="o", label=run.name)
    ax.axhline(0.94, color="grey", linestyle="--", linewidth=1, label="paper (0.94)")
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("training minutes")
    ax.set_ylabel("completion, x at 150×150, 550 agents")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
