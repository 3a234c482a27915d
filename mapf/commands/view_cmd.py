"""`mapf view [RUN_DIR] [--connect ENDPOINT]`: the live web page of a run, or of a finished one."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from pathlib import Path
from typing import Any

from mapf.view.settings import DEFAULT_LISTEN, ViewSettings, check_port, split_host_port
from mapf.wire.settings import SettingsError, load_settings

READY = "mapf view: serving"  # `mapf up --view` and the tests wait for this line


def add_parser(sub: Any) -> None:
    p = sub.add_parser("view", help="a web page showing a run live (grid, curves, services)")
    p.add_argument("run_dir", nargs="?", type=Path, default=None, metavar="RUN_DIR",
                   help="a run directory: its curves, GIFs and plots (followed while it grows); "
                        "without --connect nothing else")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="attach to the team behind this zenoh router, e.g. tcp/HOST:7447 "
                        "(default without RUN_DIR: tcp/127.0.0.1:7447, `mapf up`'s)")
    p.add_argument("--run", default=None,
                   help="the run id to follow (default: the first whose env worker is alive)")
    p.add_argument("--listen", default=None, metavar="HOST:PORT",
                   help=f"where the page is served (default {DEFAULT_LISTEN}; loopback only "
                        "unless asked)")
    p.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                   help="a zenoh json5 client config, e.g. the secure router's monitor role "
                        "(deploy/zenoh/client.monitor.json5)")
    p.set_defaults(func=run)


def settings_from(args: argparse.Namespace) -> ViewSettings:
    """Flags over MAPF_* variables; SettingsError names whatever is wrong."""
    return load_settings(ViewSettings, {
        "run": args.run, "view_listen": args.listen,
        "view_run_dir": str(args.run_dir) if args.run_dir is not None else None,
        "zenoh.connect": args.connect,
        "zenoh.config_file": str(args.zenoh_config) if args.zenoh_config else None,
        "zenoh.mode": "client",
    })


async def _serve(config: Any, banner: str) -> None:
    """uvicorn until SIGINT/SIGTERM (it handles both); `banner` once it really listens."""
    import uvicorn

    server = uvicorn.Server(config)
    task = asyncio.create_task(server.serve())
    while not server.started and not task.done():
        await asyncio.sleep(0.05)
    if server.started:
        print(banner, flush=True)
    await task


def run(args: argparse.Namespace) -> int:
    try:
        s = settings_from(args)
        host, port = split_host_port(s.view_listen)
        check_port(host, port)
    except SettingsError as e:
        print(f"mapf view: {e}", file=sys.stderr)
        return 2
    try:
        import uvicorn

        from mapf.view.app import Hub, create_app
    except ImportError as e:
        print(f"mapf view: needs the view extra (pip install -e '.[view]'): {e}", file=sys.stderr)
        return 2
    from mapf.view.files import RunDirSource
    from mapf.view.live import LiveSource
    from mapf.view.state import ViewState
    from mapf.wire.session import SessionError, open_session

    logging.basicConfig(level=s.log_level.upper(), format="%(asctime)s %(levelname)s %(message)s")
    state = ViewState()
    files = RunDirSource(s.view_run_dir, state) if s.view_run_dir is not None else None
    session = live = None
    if s.live:
        try:
            session = open_session(s.zenoh, timeout_s=s.zenoh.connect_timeout_s)
        except SessionError as e:
            print(f"mapf view: no zenoh router reachable: {e}", file=sys.stderr)
            return 3
        live = LiveSource(session, state, s.run, episodes=files is None)
    try:
        app = create_app(Hub(state, live, files))
        what = [f"run dir {s.view_run_dir}"] if files else []
        what += [f"live via {', '.join(s.zenoh.connect) or 'tcp/127.0.0.1:7447'}"] if live else []
        shown = f"[{host}]" if ":" in host else host
        banner = f"{READY} http://{shown}:{port}/ ({'; '.join(what)})"
        asyncio.run(_serve(uvicorn.Config(app, host=host, port=port, log_level="warning",
                                          ws="websockets-sansio", lifespan="on"), banner))
    finally:
        if live is not None:
            live.close()
        if session is not None:
            session.close()
    return 0
