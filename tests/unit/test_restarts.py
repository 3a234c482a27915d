"""`mapf up --restart-failed`: a dead service is restarted after a backoff and recorded; a crash
loop, a bad setting or the policy off still stop the run."""

from __future__ import annotations

import json
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapf.commands.launcher import Child, Launcher, ServiceSpec
from mapf.commands.restarts import RESTARTS, Restarter, RestartPolicy


class SleepLauncher(Launcher):
    """Children are `sleep` processes (no service code): restarts are what is tested."""

    def _spawn(self, spec: ServiceSpec) -> Child:
        log = self.log_dir / f"{spec.id}.log"
        return Child(spec, subprocess.Popen(["sleep", "60"], process_group=0), log, 0.0)


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def launcher(tmp_path: Path) -> Iterator[SleepLauncher]:
    la = SleepLauncher(tmp_path / "logs")
    la.start(ServiceSpec("agent_worker", "agent_worker-0"))
    la.start(ServiceSpec("replay", "replay"))
    try:
        yield la
    finally:
        la.stop_all(wait_s=1.0)


def kill(child: Child) -> None:
    child.popen.send_signal(signal.SIGKILL)
    child.popen.wait(5)


def events(launcher: Launcher) -> list[dict[str, object]]:
    lines = (launcher.log_dir / RESTARTS).read_text().splitlines()
    return [json.loads(line) for line in lines]


def test_a_killed_service_is_restarted_after_the_backoff_and_its_return_recorded(
    launcher: SleepLauncher,
) -> None:
    clock = Clock()
    r = Restarter(launcher, RestartPolicy(enabled=True), clock=clock)
    old = launcher.children[0]
    kill(old)
    assert r.check({}) is None
    assert launcher.children[0] is old  # not before the backoff
    clock.t += 1.0
    assert r.check({}) is None
    new = launcher.children[0]
    assert new is not old and new.popen.poll() is None
    assert json.loads((launcher.log_dir / "pids.json").read_text())["agent_worker-0"] == \
        new.popen.pid
    clock.t += 4.0
    assert r.check({"agent_worker-0": clock.t - 0.5}) is None  # its token, after the restart
    died, restarted, back = events(launcher)
    assert died["event"] == "died" and died["how"] == "was killed by SIGKILL"
    assert died["pid"] == old.popen.pid and died["returncode"] == -9
    assert restarted["event"] == "restarted" and restarted["pid"] == new.popen.pid
    assert back["event"] == "back" and back["down_s"] == pytest.approx(5.0)
    assert r.summary() == {"restarts": {"agent_worker-0": 1}, "down_at_end": []}
    assert "restarted ----" in old.log.read_text()  # a marker where its log goes on


def test_a_token_from_before_the_restart_is_not_its_return(launcher: SleepLauncher) -> None:
    clock = Clock()
    r = Restarter(launcher, RestartPolicy(enabled=True), clock=clock)
    kill(launcher.children[1])
    r.check({})
    clock.t += 1.0
    r.check({"replay": 50.0})  # the old process's token
    assert [e["event"] for e in events(launcher)] == ["died", "restarted"]
    assert r.summary()["down_at_end"] == ["replay"]


def test_without_the_policy_a_death_stops_the_run(launcher: SleepLauncher) -> None:
    r = Restarter(launcher, RestartPolicy())
    kill(launcher.children[1])
    failure = r.check({})
    assert failure is not None and failure.startswith("replay was killed by SIGKILL")
    assert not (launcher.log_dir / RESTARTS).exists()


def test_a_bad_setting_is_not_restarted(launcher: SleepLauncher) -> None:
    bad = Child(ServiceSpec("env_worker", "env_worker-0"),
                subprocess.Popen(["sh", "-c", "exit 2"]), launcher.log_dir / "e.log", 0.0)
    bad.popen.wait(5)
    launcher.children.append(bad)
    failure = Restarter(launcher, RestartPolicy(enabled=True)).check({})
    assert failure is not None and "env_worker-0 exited with code 2" in failure


def test_a_crash_loop_gives_up_after_max_restarts_in_the_window(
    launcher: SleepLauncher,
) -> None:
    clock = Clock()
    r = Restarter(launcher, RestartPolicy(enabled=True, max_restarts=2, window_s=60), clock=clock)
    backoffs = []
    for _ in range(2):
        kill(launcher.children[0])
        assert r.check({}) is None
        backoffs.append(events(launcher)[-1]["backoff_s"])
        clock.t += 10.0
        assert r.check({}) is None  # restarted
    kill(launcher.children[0])
    failure = r.check({})
    assert failure is not None and "died 3 times within 60s" in failure
    assert backoffs == [1.0, 2.0]  # doubling with each recent death


def test_deaths_outside_the_window_do_not_add_up(launcher: SleepLauncher) -> None:
    clock = Clock()
    r = Restarter(launcher, RestartPolicy(enabled=True, max_restarts=1, window_s=60), clock=clock)
    for _ in range(3):
        kill(launcher.children[0])
        assert r.check({}) is None
        clock.t += 61.0
        assert r.check({}) is None
    assert r.counts == {"agent_worker-0": 3}


def test_an_env_worker_that_finished_is_left_alone(launcher: SleepLauncher) -> None:
    done = Child(ServiceSpec("env_worker", "env_worker-0"),
                 subprocess.Popen(["true"]), launcher.log_dir / "e.log", 0.0)
    done.popen.wait(5)
    launcher.children.append(done)
    assert Restarter(launcher, RestartPolicy(enabled=True)).check({}) is None
    assert Restarter(launcher, RestartPolicy()).check({}) is None


def test_max_restarts_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="--max-restarts"):
        RestartPolicy(enabled=True, max_restarts=0)
