"""`mapf chaos`'s schedule: seeded, inside the run's quiet margins, spaced, every kind."""

from __future__ import annotations

import pytest

from mapf.commands.chaos_schedule import KINDS, make_schedule


@pytest.mark.parametrize("seed", range(20))
def test_faults_stay_out_of_the_first_and_last_minute_and_apart(seed: int) -> None:
    faults = make_schedule(seed, faults=7, minutes=10, agent_workers=2)
    assert len(faults) == 7
    times = [f.at_s for f in faults]
    assert times == sorted(times) and [f.n for f in faults] == list(range(1, 8))
    assert all(60.0 <= t <= 540.0 for t in times), times
    assert all(b - a >= 20.0 - 1e-9 for a, b in zip(times, times[1:], strict=False)), times
    assert {f.kind for f in faults} == set(KINDS)  # every kind at least once
    for f in faults:
        assert f.target in {"agent_worker-0", "agent_worker-1"} if f.kind == "agent_worker" \
            else f.target == f.kind


def test_the_same_seed_gives_the_same_schedule_and_another_seed_another() -> None:
    a = make_schedule(3, faults=5, minutes=10, agent_workers=2)
    assert a == make_schedule(3, faults=5, minutes=10, agent_workers=2)
    assert a != make_schedule(4, faults=5, minutes=10, agent_workers=2)


def test_a_short_run_with_small_margins_gets_one_of_each_kind() -> None:
    for seed in range(10):
        faults = make_schedule(seed, faults=3, minutes=1.5, agent_workers=2, margin_s=20,
                               gap_s=12)
        assert sorted(f.kind for f in faults) == sorted(KINDS)
        assert all(20 <= f.at_s <= 70 for f in faults)


def test_fewer_faults_than_kinds_are_of_different_kinds() -> None:
    faults = make_schedule(1, faults=2, minutes=10, agent_workers=1)
    assert len({f.kind for f in faults}) == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"faults": 5, "minutes": 2.0}, "--minutes 2"),  # 0 s left between the margins
    ({"faults": 30, "minutes": 10.0}, "--faults 30"),  # 29 gaps of 20 s > 480 s
    ({"faults": 0, "minutes": 10.0}, "--faults must be"),
    ({"faults": 3, "minutes": 10.0, "gap_s": -1.0}, "--gap-s"),
])
def test_a_schedule_that_cannot_fit_names_the_argument(
    kwargs: dict[str, float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        make_schedule(0, agent_workers=2, **kwargs)  # type: ignore[arg-type]
