"""Live training progress: a rich bar on a terminal, a plain line every few seconds otherwise."""

from __future__ import annotations

import sys
import time
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
from rich.progress import Progress as RichProgress


def _fmt(metrics: dict[str, Any]) -> str:
    return (
        f"ε {metrics['epsilon']:.3f} | completion {metrics['completion']:.2f} "
        f"| reward/agent {metrics['reward_per_agent']:+.2f} "
        f"| {metrics['env_steps_per_s']:.0f} env-steps/s | {metrics['updates_per_s']:.1f} updates/s"
    )


class Progress:
    """Episode counter with ε, completion, reward per agent, env-steps/s and updates/s."""

    def __init__(self, total: int, start: int = 0, plain_every_s: float = 10.0) -> None:
        self.tty = sys.stdout.isatty()
        self.plain_every_s = plain_every_s
        self._last_plain = 0.0
        self._completion_ema: float | None = None
        self._bar: RichProgress | None = None
        if self.tty:
            self._bar = RichProgress(
                TextColumn("episode"), MofNCompleteColumn(), BarColumn(),
                TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
            )
            self._task = self._bar.add_task("train", total=total, completed=start, info="")
            self._bar.start()

    def update(self, metrics: dict[str, Any]) -> None:
        c = metrics["completion"]
        ema = self._completion_ema
        self._completion_ema = c if ema is None else 0.95 * ema + 0.05 * c
        shown = {**metrics, "completion": self._completion_ema}
        if self._bar is not None:
            self._bar.update(self._task, completed=metrics["episode"], info=_fmt(shown))
        elif time.monotonic() - self._last_plain >= self.plain_every_s:
            self._last_plain = time.monotonic()
            print(f"episode {metrics['episode']} | env step {metrics['env_steps']} | {_fmt(shown)}",
                  flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
