"""The live page's state: services up/gone and their growing loss counters, curves, run dirs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mapf.view.files import RunDirSource
from mapf.view.settings import ViewSettings, split_host_port
from mapf.view.state import GREW_S, MAX_POINTS, ViewState
from mapf.wire.settings import SettingsError, load_settings


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_a_service_goes_and_comes_back() -> None:
    clock = Clock()
    s = ViewState(clock)
    s.on_alive("agent_worker", "w1", True)
    clock.t += 5
    s.on_alive("agent_worker", "w1", False)
    clock.t += 2
    (row,) = s.services_json()
    assert (row["alive"], row["for_s"]) == (False, 2.0)
    s.on_alive("agent_worker", "w1", True)
    assert s.services_json()[0]["alive"] is True


def test_loss_counters_are_highlighted_while_they_grow() -> None:
    clock = Clock()
    s = ViewState(clock)
    base = {"queue_dropped.obs": 0, "queue_dropped.ctl": 0, "rejected": 0, "seq_gaps": 0,
            "target_version": 3, "updates": 10}
    s.on_counters("agent_worker", "w1", base)
    row = s.services_json()[0]
    assert row["grew"] == [] and row["version"] == 3 and row["main"] == 10
    clock.t += 5
    s.on_counters("agent_worker", "w1", {**base, "queue_dropped.obs": 2, "queue_dropped.ctl": 1,
                                         "seq_gaps": 4})
    row = s.services_json()[0]
    assert (row["drops"], row["seq_gaps"], row["grew"]) == (3, 4, ["drops", "seq_gaps"])
    clock.t += GREW_S + 1
    assert s.services_json()[0]["grew"] == []


def test_theta_versions_of_averager_and_workers() -> None:
    s = ViewState(Clock())
    s.on_counters("target_averager", "a", {"version": 7, "rounds_closed": 7})
    s.on_counters("replay", "r", {"size": 50})
    rows = {r["service"]: r for r in s.services_json()}
    assert rows["target_averager"]["version"] == 7 and rows["replay"]["version"] is None


def test_live_episodes_become_points_with_rates() -> None:
    clock = Clock()
    s = ViewState(clock)
    s.on_counters("agent_worker", "w1", {"updates": 0})
    s.on_episode({"env": "e", "team": "0", "global_step": 100, "completion": 0.5,
                  "reward_per_agent": 1.0, "epsilon": 0.4})
    clock.t += 2
    s.on_counters("agent_worker", "w1", {"updates": 300})
    s.on_episode({"env": "e", "team": "0", "global_step": 300, "completion": 0.7,
                  "reward_per_agent": 2.0, "epsilon": 0.3})
    first, pts = s.points_since(0)
    assert first == 0 and len(pts) == 2
    assert pts[0]["env_steps_per_s"] is None and pts[1]["env_steps_per_s"] == pytest.approx(100)
    assert pts[1]["updates_per_s"] == pytest.approx(150) and pts[1]["wall_s"] == 2.0
    assert s.points_since(2) == (2, [])


def test_points_are_capped_and_numbered_on() -> None:
    s = ViewState(Clock())
    s.add_records({"completion": 0.1, "wall_s": i} for i in range(MAX_POINTS + 10))
    first, pts = s.points_since(0)
    assert first == 10 and len(pts) == MAX_POINTS and pts[0]["wall_s"] == 10


def test_records_give_curves_and_the_zero_shot_figure() -> None:
    s = ViewState(Clock())
    s.add_records([
        {"episode": 1, "completion": 0.2, "epsilon": 0.5, "wall_s": 1.0, "env_steps_per_s": 90,
         "updates_per_s": 10, "reward_per_agent": -1.0},
        {"episode": 1, "env_steps": 40, "wall_s": 2.0, "zero_shot/x150/completion": 0.31,
         "zero_shot/x150/steps_to_85": None},
        {"not": "an episode"},
    ])
    msg = s.update(0, 0)
    assert [p["completion"] for p in msg["points"]] == [0.2]
    assert msg["zero_shot"] == [{"label": "x150", "wall_s": 2.0, "completion": 0.31,
                                 "env_steps": 40}]
    assert s.update(1, 1)["points"] == [] and s.update(1, 1)["zero_shot"] == []


def test_a_run_dir_is_followed_line_by_line(tmp_path: Path) -> None:
    s = ViewState(Clock())
    src = RunDirSource(tmp_path, s)
    src.poll()  # no metrics.jsonl yet: nothing, no error
    line = json.dumps({"completion": 0.5, "wall_s": 1.0})
    with (tmp_path / "metrics.jsonl").open("w") as fh:
        fh.write(line + "\n" + line[:10])  # the second line is still being written
    src.poll()
    assert len(s.points) == 1
    with (tmp_path / "metrics.jsonl").open("a") as fh:
        fh.write(line[10:] + "\nnot json\n")
    src.poll()
    assert len(s.points) == 2


def test_run_dir_media_stay_inside_it(tmp_path: Path) -> None:
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "x.gif").write_bytes(b"GIF89a")
    (tmp_path / "tb").mkdir()
    (tmp_path / "tb" / "skip.png").write_bytes(b"")
    (tmp_path / "settings.json").write_text("{}")
    src = RunDirSource(tmp_path, ViewState(Clock()))
    assert src.media() == ["eval/x.gif"]
    assert src.file("eval/x.gif") == (tmp_path / "eval" / "x.gif").resolve()
    assert src.file("../etc/passwd") is None and src.file("settings.json") is None


def test_view_settings_name_what_is_wrong(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    assert split_host_port("[::1]:8765") == ("::1", 8765)
    for bad in ("8765", "host:", "h:0", "h:99999", ":80"):
        with pytest.raises(ValueError):
            split_host_port(bad)
    monkeypatch.setenv("MAPF_VIEW_LISTEN", "nope")
    with pytest.raises(SettingsError, match="MAPF_VIEW_LISTEN"):
        load_settings(ViewSettings)
    with pytest.raises(SettingsError, match="view_run_dir"):
        load_settings(ViewSettings, {"view_listen": "127.0.0.1:1",
                                     "view_run_dir": str(tmp_path / "missing")})
    s = load_settings(ViewSettings, {"view_listen": "127.0.0.1:1", "view_run_dir": str(tmp_path)})
    assert not s.live  # a run dir alone: no zenoh
    assert load_settings(ViewSettings, {"view_listen": "127.0.0.1:1"}).live
