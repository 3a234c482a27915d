"""`mapf router`: a zenoh router as a router-mode Python session (no zenohd binary needed)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from mapf.wire.session import Router, SessionError
from mapf.wire.settings import DEFAULT_ROUTER


def add_parser(sub: Any) -> None:
    p = sub.add_parser("router", help="run a zenoh router (router-mode Python session)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable (default {DEFAULT_ROUTER}, or "
                        "the config file's listen endpoints)")
    p.add_argument("--config", type=Path, default=None,
                   help="a zenoh json5 config (TLS, user/password, ACL); --listen overrides "
                        "its listen endpoints")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.config is not None and not args.config.is_file():
        raise FileNotFoundError(f"--config {args.config}: no such file")
    listen = args.listen or ([] if args.config is not None else [DEFAULT_ROUTER])
    import zenoh

    # RUST_LOG=zenoh::net::routing::interceptor::access_control=debug shows each ACL denial.
    zenoh.init_log_from_env_or("error")
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
    try:
        router = Router(listen or None, config_file=str(args.config) if args.config else None)
    except SessionError as e:
        print(f"mapf router: error: {e}", file=sys.stderr)
        return 2
    with router:
        where = ", ".join(router.endpoints) or "the config file's endpoints"
        print(f"mapf router: listening on {where} (Ctrl-C stops)", flush=True)
        while not stop.wait(0.5):
            pass
    return 0
