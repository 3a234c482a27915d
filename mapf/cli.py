"""The `mapf` command: up, train, eval, suite, reproduce, compare, bench, router, chaos, view."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# Each command's module, imported only when that command runs (or for the full help): the
# training commands import torch, ~3 s that `mapf router` or `mapf view` should not pay.
COMMANDS: dict[str, str] = {
    "up": "mapf.commands.up_cmd",
    "train": "mapf.commands.train_cmd",
    "eval": "mapf.commands.eval_cmd",
    "suite": "mapf.commands.suite_cmd",
    "compare": "mapf.commands.compare_cmd",
    "bench": "mapf.commands.bench_cmd",
    "router": "mapf.commands.router_cmd",
    "chaos": "mapf.commands.chaos_cmd",
    "view": "mapf.commands.view_cmd",
    "reproduce": "mapf.commands.reproduce_cmd",
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The `mapf` parser with every command, or with `only` that one (its module alone loads)."""
    parser = argparse.ArgumentParser(prog="mapf", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(module).add_parser(sub)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The command `argv` starts with, if it starts with one (else the full parser answers)."""
    return argv[0] if argv and argv[0] in COMMANDS else None


def main(argv: Sequence[str] | None = None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command_of(words))
    args = parser.parse_args(words)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"mapf {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
