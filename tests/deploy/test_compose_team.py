"""deploy/compose.team.yaml: one more team's replay, averager and agent workers, configured as
the hub's services are, each of its settings a real field, and refused without its team."""

from __future__ import annotations

import pytest

from tests.deploy.compose_files import (
    COMPOSE,
    HUB,
    SETTINGS,
    TEAM_FILE,
    Rendered,
    config,
    environment,
    field_of,
    load_with,
    python_services,
    run_config,
)

OVERRIDES = '{"teams": 3}'


@pytest.fixture(scope="module")
def team2(compose_bin: str) -> Rendered:
    doc = config(compose_bin, TEAM_FILE, MAPF_TEAM="2", MAPF_HUB=HUB,
                 MAPF_PRESET_OVERRIDES=OVERRIDES)
    return Rendered("team 2", TEAM_FILE, doc)


def test_a_team_runs_its_own_replay_averager_and_agent_workers(
    team2: Rendered, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert {m for _, m, _ in python_services(team2)} == {"replay", "target_averager",
                                                        "agent_worker"}
    for name, module, spec in python_services(team2):
        env = environment(spec)
        assert all(field_of(SETTINGS[module], v) for v in env), (name, env)
        settings = load_with(SETTINGS[module], env, monkeypatch)
        assert settings.team == "2" and settings.zenoh.connect == [HUB], name
        assert settings.train_config().teams == 3, name  # type: ignore[attr-defined]
    ids = {n: environment(s).get("MAPF_SERVICE_ID") for n, _, s in python_services(team2)}
    assert ids == {"replay": "replay-2", "target_averager": "target_averager-2",
                   "agent_worker": None}  # replicas name themselves


def test_the_team_file_sets_what_the_hub_sets(compose_bin: str, team2: Rendered) -> None:
    hub = Rendered("hub", COMPOSE, config(compose_bin, COMPOSE))
    hub_env = {m: set(environment(s)) for _, m, s in python_services(hub)}
    for _, module, spec in python_services(team2):
        assert set(environment(spec)) == hub_env[module], module


@pytest.mark.parametrize("missing", ["MAPF_TEAM", "MAPF_HUB"])
def test_the_team_file_needs_its_team_and_the_hub(compose_bin: str, missing: str) -> None:
    given = {"MAPF_TEAM": "1", "MAPF_HUB": HUB}
    del given[missing]
    r = run_config(compose_bin, TEAM_FILE, None, (), **given)
    assert r.returncode != 0 and missing in r.stderr, r.stderr
