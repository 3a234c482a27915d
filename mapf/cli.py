"""The `mapf` command: up, train, eval, suite, compare, bench, router, chaos (see docs/usage.md)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mapf.commands import (
    bench_cmd,
    chaos_cmd,
    compare_cmd,
    eval_cmd,
    router_cmd,
    suite_cmd,
    train_cmd,
    up_cmd,
    view_cmd,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mapf", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    up_cmd.add_parser(sub)
    train_cmd.add_parser(sub)
    eval_cmd.add_parser(sub)
    suite_cmd.add_parser(sub)
    compare_cmd.add_parser(sub)
    bench_cmd.add_parser(sub)
    router_cmd.add_parser(sub)
    chaos_cmd.add_parser(sub)
    view_cmd.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"mapf {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
