"""`mapf up --view` in a real headless Chromium: the grid moves, curves grow, a kill shows."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from mapf.wire.session import free_port, free_tcp_endpoint

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium")
AGENT, OPEN_GOAL, COVERED = (0xF2, 0x8E, 0x2B), (0x9E, 0xCA, 0xE1), (0x31, 0x82, 0xBD)
LEASE_S = 10.0  # zenoh's liveliness lease: the longest a vanished worker may still show up


def state(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(f"{url}api/state", timeout=5) as r:
        return dict(json.load(r))


def wait_for(pred: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if pred():
                return
        except OSError:  # the page's server not listening yet
            pass
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout_s}s waiting for {what}")
        time.sleep(0.25)


def has_color(png: bytes, rgb: tuple[int, int, int]) -> bool:
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3).astype(int)
    return bool((np.abs(a - np.array(rgb)).sum(1) <= 12).any())


def extra_agent_worker(endpoint: str, run: str, sid: str, log: Path) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
    env.update({"MAPF_RUN": run, "MAPF_PRESET": "tiny", "MAPF_ZENOH__MODE": "client",
                "MAPF_ZENOH__CONNECT": endpoint, "MAPF_SERVICE_ID": sid,
                "MAPF_METRICS_INTERVAL_S": "1", "OMP_NUM_THREADS": "1"})
    with log.open("wb") as fh:
        return subprocess.Popen([sys.executable, "-m", "services.agent_worker"], cwd=ROOT,
                                env=env, stdout=fh, stderr=subprocess.STDOUT)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (apt-get install -y chromium)")
def test_the_page_shows_a_live_tiny_run(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    endpoint, run, port = free_tcp_endpoint(), f"viewtest-{uuid.uuid4().hex[:8]}", free_port()
    url, shots = f"http://127.0.0.1:{port}/", tmp_path / "screenshots"
    shots.mkdir()
    with (tmp_path / "up.log").open("wb") as log:
        up = subprocess.Popen(
            [sys.executable, "-m", "mapf.cli", "up", "--preset", "tiny", "--agent-workers", "1",
             "--out", str(tmp_path / "run"), "--listen", endpoint, "--run", run, "--no-eval",
             "--minutes", "4", "--view", f"127.0.0.1:{port}"],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    extra = extra_agent_worker(endpoint, run, "extra-w", tmp_path / "extra-w.log")
    try:
        wait_for(lambda: state(url)["run"] == run, 60, "the view following the run")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(url)
            page.wait_for_function("window.mapfView.framesDrawn >= 2", timeout=120_000)
            grid = page.locator("#grid")
            first = grid.screenshot(path=str(shots / "grid-1.png"))
            page.wait_for_function(f"window.mapfView.framesDrawn >= "
                                   f"{page.evaluate('window.mapfView.framesDrawn') + 3}")
            second = grid.screenshot(path=str(shots / "grid-2.png"))
            assert first != second, "the grid did not change between two screenshots"
            assert has_color(second, AGENT) and (has_color(second, OPEN_GOAL)
                                                 or has_color(second, COVERED))

            count = "window.mapfView.points.filter(p => p.completion !== null).length"
            n0 = page.evaluate(count)
            page.wait_for_function(f"{count} > {n0} + 2", timeout=60_000)
            assert page.locator("#curve-completion").is_visible()

            row = 'tr[data-service-id="extra-w"]'
            page.wait_for_selector(f'{row}[data-alive="true"]', timeout=90_000)
            page.wait_for_function(  # it drives bodies: its θ⁻ version is shown
                f"document.querySelector('{row}').children[3].textContent !== '–'")
            page.screenshot(path=str(shots / "page-before-kill.png"), full_page=True)
            extra.send_signal(signal.SIGKILL)
            t0 = time.monotonic()
            page.wait_for_selector(f'{row}[data-alive="false"]', timeout=LEASE_S * 1000)
            gone_s = time.monotonic() - t0
            page.screenshot(path=str(shots / "page-after-kill.png"), full_page=True)
            if (keep := os.environ.get("MAPF_VIEW_SCREENSHOT")):  # the README's picture
                page.screenshot(path=keep, full_page=True)
            browser.close()
        assert gone_s < LEASE_S, f"shown gone after {gone_s:.1f}s"
        assert up.poll() is None, (tmp_path / "up.log").read_text()[-3000:]
        assert state(url)["viewer"]["rejected"] == 0
    finally:
        for proc in (extra, up):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT if proc is up else signal.SIGKILL)
        up.wait(60)
        extra.wait(10)
    assert up.returncode == 0, (tmp_path / "up.log").read_text()[-3000:]
    assert "live view at" in (tmp_path / "up.log").read_text()
