"""Copy a `mapf reproduce` result into the docs: RESULTS.md, its PNGs and the GIFs it links.

    python scripts/publish_results.py RUN_DIR docs/results

The run directory holds every run's checkpoints (gigabytes); this takes only what RESULTS.md
shows, and rewrites its links to runs/NAME/FILE.gif into gifs/NAME-FILE.gif.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

LINK = re.compile(r"\]\(([^)\s]+\.(?:png|gif))\)")


def target(rel: Path) -> Path:
    """Where a linked image goes: runs/NAME/FILE -> gifs/NAME-FILE; top-level ones keep theirs."""
    if len(rel.parts) == 1:
        return rel
    return Path("gifs") / "-".join(rel.parts[1:] if rel.parts[0] == "runs" else rel.parts)


def publish(src: Path, dst: Path) -> list[Path]:
    """Write dst/RESULTS.md and every image it links (all checked first); the files written."""
    text = (src / "RESULTS.md").read_text()
    links = [Path(m) for m in LINK.findall(text)]
    for rel in links:
        if rel.is_absolute() or ".." in rel.parts:
            raise ValueError(f"RESULTS.md links outside its directory: {rel}")
        if not (src / rel).is_file():
            raise ValueError(f"RESULTS.md links {rel}, which {src} lacks")
    dst.mkdir(parents=True, exist_ok=True)
    for rel in links:
        (dst / target(rel)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / rel, dst / target(rel))
    body = LINK.sub(lambda m: f"]({target(Path(m.group(1))).as_posix()})", text)
    (dst / "RESULTS.md").write_text(body)
    return [dst / "RESULTS.md", *(dst / target(rel) for rel in links)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("src", type=Path, help="the --out directory of `mapf reproduce`")
    p.add_argument("dst", type=Path, help="where to write (e.g. docs/results)")
    args = p.parse_args(argv)
    if not (args.src / "RESULTS.md").is_file():
        print(f"{args.src}: no RESULTS.md (run `mapf reproduce --out {args.src}` first)",
              file=sys.stderr)
        return 2
    try:
        files = publish(args.src, args.dst)
    except ValueError as e:
        print(f"publish_results: {e}", file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in files)
    print(f"wrote {len(files)} files ({size / 1e6:.1f} MB) to {args.dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
