"""`mapf reproduce`: the PNG figures of RESULTS.md (matplotlib's Agg canvas, no display); Fig. 9's
completion curves are `render.plot_completion`'s."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image


def _figure(width: float, height: float) -> Figure:
    """A figure on the Agg canvas: no pyplot state, no backend switch for the caller."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)


Series = Mapping[str, Mapping[int, float]]  # line label -> x -> y


def line_panels(path: Path, x_label: str, panels: Mapping[str, Series]) -> None:
    """One panel per entry (its title -> lines), side by side, markers at each point."""
    fig = _figure(5.5 * len(panels), 4)
    for i, (title, series) in enumerate(panels.items(), start=1):
        ax: Axes = fig.add_subplot(1, len(panels), i)
        for label, points in series.items():
            xs = sorted(points)
            ax.plot(xs, [points[x] for x in xs], marker="o", label=label)
        ax.set_title(title)
        ax.set_xlabel(x_label)
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=8)
    _save(fig, path)


def distributions(path: Path, samples: Mapping[int, Sequence[float]], x_label: str) -> None:
    """Fig. 7: one box with its points per team count (reward per agent per episode)."""
    fig = _figure(6, 4)
    ax = fig.add_subplot()
    keys = sorted(k for k in samples if samples[k])
    if keys:
        ax.boxplot([list(samples[k]) for k in keys], tick_labels=[str(k) for k in keys])
        for i, k in enumerate(keys, start=1):
            ax.scatter([i] * len(samples[k]), samples[k], s=8, alpha=0.5)
    ax.set_xlabel(x_label)
    ax.set_ylabel("reward per agent (episode)")
    ax.grid(alpha=0.3)
    _save(fig, path)


def last_frame(gif: Path, png: Path) -> bool:
    """Fig. 10: the final frame of an episode's GIF as a PNG; False if there is no GIF."""
    if not gif.is_file():
        return False
    with Image.open(gif) as im:
        im.seek(getattr(im, "n_frames", 1) - 1)
        im.convert("RGB").save(png)
    return True
