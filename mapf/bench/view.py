"""The live view's cost: env-steps/s of one `mapf up` in windows with a page open and without."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from mapf.wire.codec import decode
from mapf.wire.keys import ENV_WORKER, Keys
from mapf.wire.messages import MetricsMsg
from mapf.wire.pubsub import query
from mapf.wire.session import free_port, free_tcp_endpoint, open_session
from mapf.wire.settings import ZenohSettings

ROOT = Path(__file__).resolve().parents[2]
ENV_ID = "env_worker-0"  # `mapf up`'s one env worker


class Page:
    """What an open page does to the run: a WebSocket to `mapf view` taking every push."""

    def __init__(self, url: str) -> None:
        self.url, self.messages, self._stop = url, 0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        with connect(self.url) as ws:
            while not self._stop.is_set():
                try:
                    ws.recv(timeout=0.2)
                    self.messages += 1
                except TimeoutError:
                    continue
                except ConnectionClosed:  # the run ended under us: the window says so
                    return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)


def env_counters(session: Any, keys: Keys) -> dict[str, float]:
    """The env worker's counters now (GET metrics/env_worker/<id>), with the time of asking."""
    t = time.monotonic()
    for r in query(session, keys.metrics(ENV_WORKER, ENV_ID), timeout_s=2.0):
        if r.kind == "reply":
            return {**decode(MetricsMsg, r.payload).counters, "t": t}
    raise RuntimeError("the env worker did not answer its metrics query")


def wait_for(pred: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout_s:.0f}s waiting for {what}")
        time.sleep(0.5)


def run(preset: str, window_s: float, pairs: int, warmup_s: float) -> dict[str, Any]:
    """Windows off, on, off, …, off after a warm-up: medians of each kind, and `ratio`, the
    median over viewer windows of its rate / the mean of the no-viewer windows beside it."""
    endpoint, port = free_tcp_endpoint(), free_port()
    run_id = f"benchview-{os.getpid()}"
    keys = Keys(run_id)
    minutes = (warmup_s + (2 * pairs + 1) * (window_s + 1.0)) / 60 + 2.0
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
    with tempfile.TemporaryDirectory(prefix="bench_view_") as tmp:
        up = subprocess.Popen(
            [sys.executable, "-m", "mapf.cli", "up", "--preset", preset, "--no-eval",
             "--minutes", f"{minutes:.2f}", "--listen", endpoint, "--run", run_id,
             "--out", f"{tmp}/run", "--view", f"127.0.0.1:{port}", "--zero-shot-every", "0",
             "--episodes", "100000000"],  # the windows end it, not the preset's episodes
            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        session = None
        try:
            session = open_session(ZenohSettings(mode="client", connect=[endpoint]), timeout_s=60)
            wait_for(lambda: _steps(session, keys) > 0, 180, "the first env steps")
            time.sleep(warmup_s)
            rates: dict[str, list[float]] = {"off": [], "on": []}
            frames: dict[str, list[float]] = {"off": [], "on": []}
            # off, on, off, …, off: each viewer window is compared with the mean of the two
            # around it, so a rate drifting as the team learns cancels out.
            for kind in ["off", "on"] * pairs + ["off"]:
                page = Page(f"ws://127.0.0.1:{port}/ws") if kind == "on" else None
                time.sleep(1.0)  # the frame subscription reaches the env worker
                a = env_counters(session, keys)
                time.sleep(window_s)
                b = env_counters(session, keys)
                if page is not None:
                    page.close()
                rates[kind].append((b["env_steps"] - a["env_steps"]) / (b["t"] - a["t"]))
                frames[kind].append(b.get("frames_sent", 0) - a.get("frames_sent", 0))
        finally:
            if session is not None:
                session.close()
            up.terminate()
            up.wait(60)
    off, on = statistics.median(rates["off"]), statistics.median(rates["on"])
    # A viewer window that carried no frame measured nothing (the page never got its
    # subscription through): it is reported, not counted.
    pair = [r / ((a + b) / 2) for r, a, b, f in zip(rates["on"], rates["off"], rates["off"][1:],
                                                     frames["on"], strict=False) if f > 0]
    if not pair:
        raise RuntimeError("no viewer window carried a frame: the page never saw the grid")
    return {"bench": "view", "preset": preset, "window_s": window_s, "pairs": pairs,
            "env_steps_per_s_no_viewer": round(off, 1), "env_steps_per_s_viewer": round(on, 1),
            "ratio": round(statistics.median(pair), 4), "pair_ratios": [round(p, 3) for p in pair],
            "windows": {k: [round(r, 1) for r in v] for k, v in rates.items()},
            "frames_sent": frames,
            "viewer_windows_without_frames": sum(f == 0 for f in frames["on"])}


def _steps(session: Any, keys: Keys) -> float:
    try:
        return float(env_counters(session, keys).get("env_steps", 0))
    except RuntimeError:
        return 0.0

