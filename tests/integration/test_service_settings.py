"""Service settings: a bad MAPF_ variable stops a service at start, exit 2, naming the variable."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from mapf.wire.session import free_tcp_endpoint
from mapf.wire.settings import SettingsError, load_settings
from services.agent_worker.settings import AgentSettings
from services.env_worker.settings import EnvSettings
from services.replay.settings import ReplaySettings
from services.target_averager.settings import AveragerSettings
from tests.integration.services_helpers import ROOT

BAD = [  # service, variable, value, what the message must say
    ("replay", "MAPF_CAPACITY", "0", "greater than or equal to 1"),
    ("replay", "MAPF_SAMPLES_PER_INSERT", "-2", "greater than 0"),
    ("target_averager", "MAPF_PRESET_OVERRIDES", '{"lr": -1}', "lr"),
    ("target_averager", "MAPF_PRESET_OVERRIDES", "{not json", "MAPF_PRESET_OVERRIDES"),
    ("env_worker", "MAPF_ACTION_DEADLINE_S", "soon", "valid number"),
    ("env_worker", "MAPF_ENV_ID", "a/b", "may not contain"),
    ("agent_worker", "MAPF_DEVICE", "tpu", "cpu, cuda"),
    ("agent_worker", "MAPF_TORCH_THREADS", "0", "greater than or equal to 1"),
    ("agent_worker", "MAPF_CPUS", "4096", "not available here"),
    ("agent_worker", "MAPF_CPUS", "0-x", "not a CPU list"),
    ("agent_worker", "MAPF_BATCHES_PER_QUERY", "0", "greater than or equal to 1"),
    ("agent_worker", "MAPF_PRESET", "huge", "unknown preset"),
    ("env_worker", "MAPF_COMMIT_ON", "touch", "must be one of stay, enter"),
]


def test_a_bad_variable_stops_each_service_with_exit_2() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
    # No router is needed: settings are read before the session opens. All run at once.
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", f"services.{svc}"], cwd=ROOT, env={**env, var: value},
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for svc, var, value, _ in BAD
    ]
    for (svc, var, _, says), p in zip(BAD, procs, strict=True):
        _, err = p.communicate(timeout=120)
        assert p.returncode == 2, (svc, var, err)
        assert var in err and says in err, (svc, var, err)


@pytest.mark.parametrize("cls", [ReplaySettings, AveragerSettings, EnvSettings, AgentSettings])
def test_defaults_load_and_overrides_apply(
    cls: type[ReplaySettings], monkeypatch: pytest.MonkeyPatch
) -> None:
    for k in list(os.environ):
        if k.startswith("MAPF_"):
            monkeypatch.delenv(k)
    monkeypatch.setenv("MAPF_PRESET", "tiny")
    monkeypatch.setenv("MAPF_PRESET_OVERRIDES", '{"target_every": 7, "seed": 3}')
    s = load_settings(cls)
    cfg = s.train_config()
    assert (cfg.name, cfg.target_every, cfg.seed) == ("tiny", 7, 3)
    assert cfg.commit_on == "stay"
    monkeypatch.setenv("MAPF_COMMIT_ON", "enter")  # on top of the overrides
    assert load_settings(cls).train_config().commit_on == "enter"
    monkeypatch.setenv("MAPF_PRESET_OVERRIDES", '{"no_such_field": 1}')
    with pytest.raises(SettingsError, match="MAPF_PRESET_OVERRIDES: unknown preset field"):
        load_settings(cls)


def test_replay_limiter_settings_are_checked_together(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPF_SAMPLES_PER_INSERT", "8")
    monkeypatch.setenv("MAPF_ERROR_BUFFER", "2")  # Reverb's rule: >= max(1, SPI)
    with pytest.raises(SettingsError, match=r"MAPF_ERROR_BUFFER: must be >= max\(1, "):
        load_settings(ReplaySettings)


def test_no_router_exits_3_and_a_stop_while_waiting_is_clean() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
    env["MAPF_ZENOH__CONNECT"] = free_tcp_endpoint()  # nobody listens there
    cmd = [sys.executable, "-m", "services.replay"]
    gives_up = subprocess.Popen(cmd, cwd=ROOT, env={**env, "MAPF_ZENOH__CONNECT_TIMEOUT_S": "1"},
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    waiting = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    out, _ = gives_up.communicate(timeout=60)
    assert gives_up.returncode == 3 and "zenoh.open failed" in out
    time.sleep(1.0)  # well inside its 30 s of retrying
    waiting.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    assert waiting.wait(10) == 0 and time.monotonic() - t0 < 5
