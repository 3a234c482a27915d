"""`mapf up`'s command line (the options only; up_cmd.py runs them)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from mapf.commands import up_view, zero_shot
from mapf.commands.argtypes import non_negative_int, positive_float, positive_int
from mapf.commands.restarts import RestartPolicy
from mapf.wire.settings import DEFAULT_ROUTER


def add_arguments(p: Any) -> None:
    p.add_argument("--preset", default=None, help="tiny | small | paper (default small)")
    p.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                   help="continue the `mapf up` run in RUN_DIR where it stopped (its settings; "
                        "--episodes is the run's total, --minutes a further budget)")
    p.add_argument("--agent-workers", type=positive_int, default=2, help="agent worker processes")
    p.add_argument("--agent-threads", type=positive_int, default=1,
                   help="torch threads per agent worker (default 1: processes share the cores)")
    p.add_argument("--env-workers", type=positive_int, default=1, help="env worker processes")
    p.add_argument("--pin", action=argparse.BooleanOptionalAction, default=True,
                   help="give each agent worker its own core(s) when there are enough "
                        "(default on)")
    p.add_argument("--minutes", type=positive_float, default=None,
                   help="wall-clock training budget")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default runs/<preset>-up-<time>)")
    p.add_argument("--listen", default=None,
                   help=f"the router's endpoint (default {DEFAULT_ROUTER})")
    p.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help="join the router already at ENDPOINT (e.g. a `mapf router`) instead of "
                        "starting one; it must answer within 10 s")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                   help="how the services join: peer (default: they also talk to each other "
                        "directly on loopback; the router keeps discovery and outside "
                        "watchers) or client (every message through the router)")
    p.add_argument("--run", default=None, help="run id in the keys (default: from --out)")
    p.add_argument("--device", default="cpu", help="agent workers' device: cpu | cuda")
    p.add_argument("--seed", type=non_negative_int, default=None)
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="override the preset's episode count")
    p.add_argument("--teams", type=positive_int, default=None,
                   help="teams sharing the world (1-5; default the preset's): each its own "
                        "replay, averager and --agent-workers agent workers")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any preset field, e.g. --set lr=1e-3")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    p.add_argument("--restart-failed", action="store_true",
                   help="start a service that dies (killed, or a non-zero exit other than a bad "
                        "setting's 2) again after a backoff, recorded in logs/restarts.jsonl; "
                        "default: a dead service stops the run")
    p.add_argument("--max-restarts", type=positive_int, default=RestartPolicy.max_restarts,
                   help=f"with --restart-failed: give up when a service dies more than this "
                        f"many times within {RestartPolicy.window_s:.0f}s (default "
                        f"{RestartPolicy.max_restarts})")
    zero_shot.add_argument(p)
    up_view.add_argument(p)


def restart_policy(args: argparse.Namespace) -> RestartPolicy:
    return RestartPolicy(enabled=args.restart_failed, max_restarts=args.max_restarts)
