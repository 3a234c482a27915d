"""`mapf reproduce`: the grid each budget runs, and how an interrupted run resumes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mapf.commands.reproduce_jobs import _resume_args, trained_minutes
from mapf.commands.reproduce_plan import ABLATIONS, METHODS, get_budget, plan
from mapf.learn.presets import get_preset


def test_the_small_grid_covers_every_figure_once() -> None:
    budget = get_budget("small")
    jobs = plan(budget)
    names = [j.name for j in jobs]
    assert len(names) == len(set(names))
    for method in METHODS:  # Fig. 4: every method at every k (the lead net from k = 2)
        ks = {j.k for j in jobs if j.method == method and j.teams == 1 and not j.ablation}
        assert ks == set(budget.ks) - ({1} if method == "centralised" else set())
    for k in budget.team_ks:  # Figs. 5–8
        assert {j.teams for j in jobs if j.k == k and j.method == "mapf-dqn"
                and not j.ablation} == set(budget.teams)
    assert {j.ablation for j in jobs if j.ablation} == set(ABLATIONS)
    assert any(j.method == "independent" and j.k == budget.main_k for j in jobs)
    # 29 runs of 5 minutes, two side by side: about 73 minutes of training in 2 hours.
    assert len(jobs) * budget.minutes / budget.parallel <= 80
    # The runs Fig. 9 needs come first; exactly one run shows the shapes.
    first = [j for j in jobs[: len(METHODS)]]
    assert all(j.is_main(budget) for j in first)
    assert sum(j.shows_shapes(budget) for j in jobs) == 1


def test_a_job_trains_what_its_name_says() -> None:
    budget = get_budget("small")
    job = next(j for j in plan(budget) if j.ablation == "mean_target")
    args = job.train_args(budget)
    assert job.name == "mapf-dqn-no-mean-target-k5-t1-s0"
    assert args[args.index("--preset") + 1] == "small"
    sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    assert {"k=5", "teams=1", "mean_target=false"} <= set(sets)
    cfg = get_preset("small").model_validate(
        {**get_preset("small").model_dump(),
         **{s.split("=")[0]: json.loads(s.split("=")[1]) for s in sets}})
    assert cfg.k == 5 and not cfg.mean_target and cfg.eps_decay_episodes == 100


def test_trained_minutes_add_up_the_resumed_segments(tmp_path: Path) -> None:
    lines = [{"wall_s": 30.0}, {"wall_s": 90.0}, {"wall_s": 12.0}, {"wall_s": 60.0}]
    (tmp_path / "metrics.jsonl").write_text(
        "\n".join(json.dumps(x) for x in lines) + "\n{\"wall_s\": 7")  # cut short
    assert trained_minutes(tmp_path) == pytest.approx((90 + 60) / 60)
    assert trained_minutes(tmp_path / "none") == 0.0


def test_a_resumed_run_keeps_its_own_settings() -> None:
    budget = get_budget("small")
    args = _resume_args(plan(budget)[0].train_args(budget))
    assert "--set" not in args and "--preset" not in args and "--method" not in args
    assert args[args.index("--minutes") + 1] == str(budget.minutes) and "--no-eval" in args


def test_an_unknown_budget_names_the_choices() -> None:
    with pytest.raises(ValueError, match="paper"):
        get_budget("huge")
