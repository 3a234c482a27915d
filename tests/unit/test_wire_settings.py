"""Settings: MAPF_* variables (nested with __), errors that name the variable, zenoh_config."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from mapf.wire.settings import (
    DEFAULT_ROUTER,
    ServiceSettings,
    SettingsError,
    ZenohSettings,
    load_settings,
    zenoh_config,
)


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in list(os.environ):
        if name.upper().startswith("MAPF_"):
            monkeypatch.delenv(name)


def _cfg(conf: object, key: str) -> object:
    return json.loads(conf.get_json(key))  # type: ignore[attr-defined]


def test_defaults() -> None:
    s = load_settings(ServiceSettings)
    assert (s.run, s.team, s.preset, s.log_level) == ("default", "0", "small", "INFO")
    assert s.zenoh.mode == "client" and s.zenoh.connect == [] and not s.zenoh.multicast_scouting
    assert s.service_id.endswith(f"-{os.getpid()}") and "/" not in s.service_id
    assert s.keys().target("0") == "mapf/default/target/0"


def test_environment_with_nested_delimiter(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPF_RUN", "exp1")
    monkeypatch.setenv("MAPF_TEAM", "blue")
    monkeypatch.setenv("MAPF_PRESET", "tiny")
    monkeypatch.setenv("MAPF_LOG_LEVEL", "debug")
    monkeypatch.setenv("MAPF_SERVICE_ID", "worker-7")
    monkeypatch.setenv("MAPF_ZENOH__MODE", "peer")
    monkeypatch.setenv("MAPF_ZENOH__CONNECT", "tcp/10.0.0.1:7447, tls/hub:7448")
    monkeypatch.setenv("MAPF_ZENOH__LISTEN", '["tcp/0.0.0.0:7447"]')
    monkeypatch.setenv("MAPF_ZENOH__MULTICAST_SCOUTING", "true")
    s = load_settings(ServiceSettings)
    assert (s.run, s.team, s.preset, s.log_level, s.service_id) == (
        "exp1", "blue", "tiny", "DEBUG", "worker-7"
    )
    assert s.zenoh.mode == "peer"
    assert s.zenoh.connect == ["tcp/10.0.0.1:7447", "tls/hub:7448"]
    assert s.zenoh.listen == ["tcp/0.0.0.0:7447"]
    assert s.zenoh.multicast_scouting


def test_overrides_win_and_merge_with_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPF_ZENOH__CONNECT", "tcp/a:1")
    s = load_settings(ServiceSettings, {"run": "cli", "zenoh.mode": "peer", "team": None})
    assert (s.run, s.team, s.zenoh.mode, s.zenoh.connect) == ("cli", "0", "peer", ["tcp/a:1"])


def test_errors_name_every_bad_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPF_ZENOH__MODE", "bogus")
    monkeypatch.setenv("MAPF_RUN", "a/b")
    monkeypatch.setenv("MAPF_PRESET", "huge")
    monkeypatch.setenv("MAPF_METRICS_INTERVAL_S", "-1")
    monkeypatch.setenv("MAPF_ZENOH__CONNECT", "tcp/a:1,nonsense")
    monkeypatch.setenv("MAPF_ZENOH__MDOE", "client")  # a typo in a nested name
    with pytest.raises(SettingsError) as info:
        load_settings(ServiceSettings)
    text = str(info.value)
    assert "MAPF_ZENOH__MODE: must be one of client, peer, router (got 'bogus')" in text
    assert "MAPF_RUN: " in text and "'/'" in text
    assert "MAPF_PRESET: unknown preset 'huge'; choose one of paper, small, tiny" in text
    assert "MAPF_METRICS_INTERVAL_S: " in text
    assert "MAPF_ZENOH__CONNECT: 'nonsense' is not a zenoh endpoint" in text
    assert "MAPF_ZENOH__MDOE: " in text
    assert len(text.splitlines()) == 7


def test_bad_override_is_named_as_such() -> None:
    with pytest.raises(SettingsError, match=r"zenoh\.mode \(override\): must be one of"):
        load_settings(ServiceSettings, {"zenoh.mode": "hub"})


def test_unparseable_values_become_settings_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPF_ZENOH__LISTEN", "[not json")
    with pytest.raises(SettingsError):
        load_settings(ServiceSettings)
    monkeypatch.delenv("MAPF_ZENOH__LISTEN")
    monkeypatch.setenv("MAPF_ZENOH__CONFIG_FILE", "/nonexistent/wire_zenoh.json5")
    with pytest.raises(SettingsError, match="MAPF_ZENOH__CONFIG_FILE"):
        load_settings(ServiceSettings)


def test_zenoh_config_from_settings() -> None:
    conf = zenoh_config(ZenohSettings(mode="peer", connect=["tcp/1.2.3.4:7447"],
                                      listen=["tcp/0.0.0.0:7000"]))
    assert _cfg(conf, "mode") == "peer"
    assert _cfg(conf, "connect/endpoints") == ["tcp/1.2.3.4:7447"]
    assert _cfg(conf, "listen/endpoints") == ["tcp/0.0.0.0:7000"]
    assert _cfg(conf, "scouting/multicast/enabled") is False
    assert _cfg(conf, "transport/shared_memory/enabled") is True  # zenoh's default
    conf = zenoh_config(ZenohSettings(shared_memory=False))
    assert _cfg(conf, "transport/shared_memory/enabled") is False


def test_client_without_endpoints_goes_to_the_local_router() -> None:
    conf = zenoh_config(load_settings(ServiceSettings))
    assert _cfg(conf, "mode") == "client"
    assert _cfg(conf, "connect/endpoints") == [DEFAULT_ROUTER]
    assert _cfg(conf, "scouting/multicast/enabled") is False


def test_config_file_is_the_base(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = tmp_path / "wire_zenoh.json5"
    f.write_text(
        '{ mode: "peer", connect: { endpoints: ["tls/hub:7447"] },\n'
        '  scouting: { multicast: { enabled: true } },  // comments are json5\n'
        '  transport: { link: { rx: { max_message_size: 123456789 } },\n'
        '               shared_memory: { enabled: false } } }'
    )
    monkeypatch.setenv("MAPF_ZENOH__CONFIG_FILE", str(f))
    conf = zenoh_config(load_settings(ServiceSettings))
    assert _cfg(conf, "mode") == "peer"  # the file's, as no MAPF_ZENOH__MODE was given
    assert _cfg(conf, "connect/endpoints") == ["tls/hub:7447"]
    assert _cfg(conf, "transport/link/rx/max_message_size") == 123456789
    assert _cfg(conf, "transport/shared_memory/enabled") is False  # the file's
    assert _cfg(conf, "scouting/multicast/enabled") is False  # ours, always
    monkeypatch.setenv("MAPF_ZENOH__SHARED_MEMORY", "true")
    conf = zenoh_config(load_settings(ServiceSettings))
    assert _cfg(conf, "transport/shared_memory/enabled") is True  # the variable's
    monkeypatch.setenv("MAPF_ZENOH__MODE", "client")
    monkeypatch.setenv("MAPF_ZENOH__CONNECT", "tcp/other:7447")
    conf = zenoh_config(load_settings(ServiceSettings))
    assert _cfg(conf, "mode") == "client"
    assert _cfg(conf, "connect/endpoints") == ["tcp/other:7447"]


def test_subclasses_add_their_own_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    class WorkerSettings(ServiceSettings):
        slots: int = 4

    monkeypatch.setenv("MAPF_SLOTS", "32")
    assert load_settings(WorkerSettings).slots == 32
    monkeypatch.setenv("MAPF_SLOTS", "many")
    with pytest.raises(SettingsError, match="MAPF_SLOTS: "):
        load_settings(WorkerSettings)
