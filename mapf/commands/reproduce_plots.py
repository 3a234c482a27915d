"""`mapf reproduce`: the PNG figures of RESULTS.md (matplotlib, no display)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
from PIL import Image  # noqa: E402

Series = Mapping[str, Mapping[int, float]]  # line label -> x -> y


def line_panels(path: Path, x_label: str, panels: Mapping[str, Series]) -> None:
    """One panel per entry (its title -> lines), side by side, markers at each point."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (title, series) in zip(axes[0], panels.items(), strict=True):
        for label, points in series.items():
            xs = sorted(points)
            ax.plot(xs, [points[x] for x in xs], marker="o", label=label)
        ax.set_title(title)
        ax.set_xlabel(x_label)
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def distributions(path: Path, samples: Mapping[int, Sequence[float]], x_label: str) -> None:
    """Fig. 7: one box with its points per team count (reward per agent per episode)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    keys = sorted(k for k in samples if samples[k])
    if keys:
        ax.boxplot([list(samples[k]) for k in keys], tick_labels=[str(k) for k in keys])
        for i, k in enumerate(keys, start=1):
            ax.scatter([i] * len(samples[k]), samples[k], s=8, alpha=0.5)
    ax.set_xlabel(x_label)
    ax.set_ylabel("reward per agent (episode)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def curves(path: Path, lines: Mapping[str, Sequence[float]], title: str) -> None:
    """Fig. 9: completion over the episode's steps, one line per method or baseline."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, curve in lines.items():
        ax.plot(range(1, len(curve) + 1), curve, label=label)
    ax.axhline(0.85, color="grey", ls="--", lw=0.8)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("step")
    ax.set_ylabel("completion")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def last_frame(gif: Path, png: Path) -> bool:
    """Fig. 10: the final frame of an episode's GIF as a PNG; False if there is no GIF."""
    if not gif.is_file():
        return False
    with Image.open(gif) as im:
        im.seek(getattr(im, "n_frames", 1) - 1)
        im.convert("RGB").save(png)
    return True
