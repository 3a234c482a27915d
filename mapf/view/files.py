"""The run-directory source: metrics.jsonl followed as it grows, the evaluation GIFs and plots."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from mapf.rundir import METRICS
from mapf.view.state import ViewState

log = logging.getLogger("mapf.view")
MEDIA = (".gif", ".png", ".jpg", ".jpeg", ".svg")
MAX_MEDIA = 200
SKIP_DIRS = {"tb", "checkpoint", "logs", "snapshots"}


class RunDirSource:
    """Reads only complete lines past the last offset: a run still writing is followed live."""

    def __init__(self, run_dir: Path, state: ViewState) -> None:
        self.dir = Path(run_dir).resolve()
        self.state = state
        self.offset = 0

    def poll(self) -> None:
        self._metrics()
        self.state.media = self.media()

    def _metrics(self) -> None:
        path = self.dir / METRICS
        try:
            with open(path, "rb") as fh:
                fh.seek(self.offset)
                chunk = fh.read()
        except FileNotFoundError:
            return
        end = chunk.rfind(b"\n") + 1  # a half-written last line waits for the next poll
        self.offset += end
        records = []
        for line in chunk[:end].splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                log.warning("%s: skipping a line that is not JSON", path)
                continue
            if isinstance(rec, dict):
                records.append(rec)
        self.state.add_records(records)

    def media(self) -> list[str]:
        """GIFs and plots anywhere in the run directory but TensorBoard and checkpoints."""
        out = []
        for p in sorted(self.dir.rglob("*")):
            rel = p.relative_to(self.dir)
            if rel.parts and rel.parts[0] in SKIP_DIRS:
                continue
            if p.suffix.lower() in MEDIA and p.is_file():
                out.append(rel.as_posix())
                if len(out) >= MAX_MEDIA:
                    break
        return out

    def file(self, rel: str) -> Path | None:
        """The media file `rel` names, only if it lies inside the run directory."""
        p = (self.dir / rel).resolve()
        if not p.is_relative_to(self.dir) or p.suffix.lower() not in MEDIA or not p.is_file():
            return None
        return p
