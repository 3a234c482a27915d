"""`mapf up`: a whole embedded distributed run, Ctrl-C, a dying service, and a taken port."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from mapf.wire.session import free_tcp_endpoint
from tests.integration.services_helpers import lines_of, zenoh_cli_subscribe

ROOT = Path(__file__).resolve().parents[2]


def mapf(*args: str, timeout: float = 300, env: dict[str, str] | None = None,
         ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mapf.cli", *args], capture_output=True, text=True, cwd=ROOT,
        timeout=timeout, env=env,
    )


def run_id() -> str:
    return f"uptest-{uuid.uuid4().hex[:8]}"


def procs_of_run(run: str) -> list[int]:
    """Pids whose environment says MAPF_RUN=<run>: the services of that run, wherever they are."""
    needle = f"MAPF_RUN={run}\0".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if needle in (entry / "environ").read_bytes():
                pids.append(int(entry.name))
        except OSError:  # gone meanwhile, or not ours
            continue
    return pids


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # reused by someone else's process: not ours
        return False
    return True


def assert_no_children(out: Path, run: str) -> None:
    pids = json.loads((out / "logs" / "pids.json").read_text())
    assert set(pids) >= {"mapf_up", "replay", "target_averager", "env_worker-0"}
    left = {name: pid for name, pid in pids.items() if name != "mapf_up" and pid_alive(pid)}
    assert not left, f"still running: {left}"
    assert not procs_of_run(run), f"processes of run {run} left: {procs_of_run(run)}"


def wait_for(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout_s}s waiting for {what}")
        time.sleep(0.2)


def metrics_lines(out: Path) -> list[str]:
    path = out / "metrics.jsonl"
    return path.read_text().splitlines() if path.exists() else []


@pytest.mark.slow
def test_up_tiny_run_writes_a_run_dir_that_eval_reads(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    # Two held-out episodes keep the final evaluation short; it is train --local's own code.
    done = mapf("up", "--preset", "tiny", "--agent-workers", "2", "--minutes", "1", "--out",
                str(out), "--listen", free_tcp_endpoint(), "--run", run, "--set",
                "eval_episodes=2", timeout=240)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    settings = json.loads((out / "settings.json").read_text())
    assert settings["runner"] == "up" and settings["config"]["name"] == "tiny"
    records = [json.loads(line) for line in metrics_lines(out)]
    assert records, "no episode lines"
    assert [r["episode"] for r in records] == list(range(1, len(records) + 1))
    for key in ("epsilon", "completion", "reward_per_agent", "env_steps", "env_steps_per_s",
                "updates_per_s", "env"):
        assert key in records[-1], key
    assert records[-1]["env_steps"] > 0 and records[-1]["updates"] > 0
    assert list((out / "tb").glob("events.*")), "TensorBoard scalars missing"
    for name in ("replay", "target_averager", "agent_worker-0", "agent_worker-1",
                 "env_worker-0"):
        assert (out / "logs" / f"{name}.log").is_file(), name
    assert (out / "checkpoint" / "replay" / "DONE.json").is_file()  # written at the clean stop
    assert (out / "eval" / "summary.json").is_file()  # the final evaluation ran
    assert "random/learned" in json.loads(done.stdout.strip().splitlines()[-1])
    target = torch.load(out / "target.pt")
    assert target["version"] >= 1 and target["k"] == settings["config"]["k"]  # rounds closed
    average = torch.load(out / "average.pt")  # θ̄ from half the minutes on, what eval loads
    assert average["rounds"] >= 1 and average["version"] <= target["version"]
    assert "evaluating θ̄" in done.stdout
    assert_no_children(out, run)

    summary = tmp_path / "out.json"
    ev = mapf("eval", str(out), "--episodes", "3", "--json", str(summary))
    assert ev.returncode == 0, ev.stderr
    assert 0.0 <= json.loads(summary.read_text())["completion"] <= 1.0


def start_training(
    tmp_path: Path, out: Path, run: str, listen: str | None = None
) -> subprocess.Popen[bytes]:
    """`mapf up` in the background, returned once its first episode is in metrics.jsonl."""
    with (tmp_path / "up.log").open("w") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mapf.cli", "up", "--preset", "tiny", "--agent-workers", "2",
             "--out", str(out), "--listen", listen or free_tcp_endpoint(), "--run", run,
             "--no-eval"],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
        )
    try:
        wait_for(lambda: len(metrics_lines(out)) >= 1 or proc.poll() is not None, 90,
                 "a first episode")
    except BaseException:
        proc.kill()
        proc.wait(10)
        raise
    assert proc.poll() is None, (tmp_path / "up.log").read_text()[-3000:]
    return proc


@pytest.mark.slow
def test_sigint_stops_everything_within_seconds(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    proc = start_training(tmp_path, out, run)
    try:
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(15)
        assert time.monotonic() - t0 < 10, f"took {time.monotonic() - t0:.1f}s"
        assert rc == 0, (tmp_path / "up.log").read_text()[-3000:]
        assert_no_children(out, run)
        assert (out / "target.pt").is_file()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


@pytest.mark.slow
def test_zenoh_cli_on_the_router_sees_the_peer_services_traffic(tmp_path: Path) -> None:
    """The services talk peer to peer; a `zenoh` client on the router still sees obs and acts."""
    out, run, listen = tmp_path / "run", run_id(), free_tcp_endpoint()
    proc = start_training(tmp_path, out, run, listen)
    cli = subprocess.Popen(
        zenoh_cli_subscribe(listen, f"mapf/{run}/env/**"),
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    lines = lines_of(cli.stdout)  # readline blocks: a silent CLI must fail, not hang
    try:
        kinds: set[str] = set()
        deadline = time.monotonic() + 60
        while not {"obs", "act"} <= kinds and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                kinds.add(json.loads(lines.get(timeout=1.0)).get("type", "?"))
        assert {"obs", "act"} <= kinds and "?" not in kinds, kinds  # "?": undecodable
        assert proc.poll() is None, (tmp_path / "up.log").read_text()[-3000:]
    finally:
        cli.kill()
        cli.wait(10)
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    assert_no_children(out, run)


def zenoh_threads(pid: int) -> set[str]:
    """Names of the process's zenoh runtime threads (app-0, rx-1, tx-0, …)."""
    names = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            name = (task / "comm").read_text().strip()
            if name.split("-")[0] in {"app", "acc", "tx", "rx", "net"}:
                names.add(name)
    return names


@pytest.mark.slow
def test_killing_mapf_up_leaves_no_orphans(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    proc = start_training(tmp_path, out, run)
    assert len(procs_of_run(run)) == 5
    # Every service's zenoh runs on its app runtime (mapf.wire.session.SERVICE_RUNTIME): one worker
    # thread, plus tokio's blocking threads (app-1, …), which sit idle while it trains.
    threads = {pid: zenoh_threads(pid) for pid in procs_of_run(run)}
    assert all("app-0" in t and all(n.startswith("app-") for n in t) for t in threads.values()), (
        threads)
    proc.kill()  # SIGKILL: no finally runs; the kernel's parent-death signal must do it
    proc.wait(10)
    try:
        wait_for(lambda: not procs_of_run(run), 15, f"the services of {run} to exit")
    except AssertionError as e:  # name who is left, and in what state
        raise AssertionError(f"{e}: {describe(procs_of_run(run))}") from None


def describe(pids: list[int]) -> dict[int, str]:
    """Each pid's command line and state (for a failure message)."""
    out: dict[int, str] = {}
    for pid in pids:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            status = Path(f"/proc/{pid}/status").read_text().splitlines()
            state = next((line for line in status if line.startswith("State:")), "State: ?")
            out[pid] = f"{cmd.strip()} ({state})"
        except OSError:
            out[pid] = "gone"
    return out


@pytest.mark.slow
def test_a_dying_service_is_reported_and_stops_the_run(tmp_path: Path) -> None:
    out, run = tmp_path / "run", run_id()
    # An invalid setting makes the env worker exit 2 at start: mapf up passes MAPF_* through.
    env = {**os.environ, "MAPF_ACTION_DEADLINE_S": "-1"}
    done = mapf("up", "--preset", "tiny", "--agent-workers", "1", "--out", str(out),
                "--listen", free_tcp_endpoint(), "--run", run, timeout=120, env=env)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "env_worker-0 exited with code 2" in done.stderr
    assert "MAPF_ACTION_DEADLINE_S" in done.stderr  # the last lines of its log
    assert_no_children(out, run)


@pytest.mark.slow
def test_a_taken_port_is_a_clear_error(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        done = mapf("up", "--preset", "tiny", "--out", str(tmp_path / "run"), "--listen",
                    endpoint, timeout=60)
    assert done.returncode == 2
    assert endpoint in done.stderr and "already in use" in done.stderr
    assert not (tmp_path / "run").exists()  # nothing was started


@pytest.mark.slow
def test_connect_to_no_router_is_a_clear_error(tmp_path: Path) -> None:
    endpoint = free_tcp_endpoint()  # nothing listens there
    done = mapf("up", "--preset", "tiny", "--out", str(tmp_path / "run"), "--connect", endpoint,
                timeout=90)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"--connect {endpoint}: no zenoh router answered there" in done.stderr
    assert not (tmp_path / "run").exists()  # nothing was started
