"""Bad command-line input stops with exit 2 and a message naming the flag, before any work."""

from __future__ import annotations

import pytest

from mapf.cli import main

BAD_FLAGS = [
    (["eval", "--policy", "random", "--k", "2", "--size", "0"], "--size: must be a positive"),
    (["eval", "--policy", "random", "--k", "2", "--size", "8", "--steps", "0"], "--steps"),
    (["eval", "--policy", "random", "--k", "2", "--size", "8", "--episodes", "0"], "--episodes"),
    (["eval", "--policy", "random", "--k", "2", "--size", "8", "--agents", "-3"], "--agents"),
    (["eval", "--policy", "random", "--k", "2", "--size", "8", "--seed", "-1"], "--seed"),
    (["eval", "--policy", "random", "--k", "2", "--size", "abc"], "not an integer: 'abc'"),
    (["train", "--local", "--minutes", "-1"], "--minutes: must be more than 0"),
    (["train", "--local", "--minutes", "nan"], "--minutes: not a finite number"),
    (["train", "--local", "--episodes", "0"], "--episodes"),
    (["train", "--local", "--threads", "0"], "--threads"),
    (["up", "--minutes", "0"], "--minutes"),
    (["up", "--agent-workers", "0"], "--agent-workers"),
    (["up", "--env-workers", "0"], "--env-workers"),
    (["up", "--agent-threads", "0"], "--agent-threads"),
    (["suite", "runs/none", "--episodes", "0"], "--episodes"),
    (["compare", "a", "b", "--points", "0"], "--points"),
    (["bench", "world", "--agents", "0"], "--agents"),
    (["bench", "world", "--against", "magent3"], "--against"),
    (["bench", "learner", "--updates", "0"], "--updates"),
    (["bench", "scaling", "--runner-sides", "16,x"], "--runner-sides: not an integer"),
    (["bench", "scaling", "--runner-sides", ","], "--runner-sides: need at least one"),
]


@pytest.mark.parametrize(("argv", "message"), BAD_FLAGS)
def test_bad_numbers_stop_at_parse_time(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(("pair", "message"), [
    ("foo", "--set 'foo': expected KEY=VALUE"),
    ("lrr=1", "no preset field 'lrr' (did you mean lr?)"),
    ("lr=abc", "bad setting: lr='abc': Input should be a valid number"),
    ("size_min=500", "size_min (500) > size_max"),
])
def test_bad_overrides_name_the_field(
    pair: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", "--local", "--preset", "tiny", "--set", pair]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and "errors.pydantic.dev" not in err


def test_baseline_without_run_dir_names_what_is_missing(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["eval", "--policy", "greedy", "--size", "3"]) == 2
    err = capsys.readouterr().err
    assert "needs --k" in err and "--size and" not in err


def test_chaos_side_by_side_needs_a_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["chaos", "--preset", "tiny", "--side-by-side"]) == 2
    assert "--side-by-side" in capsys.readouterr().err
