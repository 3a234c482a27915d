"""θ̄, the tail average of θ⁻: which rounds enter it, its file, and what evaluation loads."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mapf.commands.evaluation import default_network, load_target
from mapf.commands.targets import AVERAGE, TARGET, RunAverage, run_fraction, write_network
from mapf.learn.averaging import TailAverage
from mapf.learn.ensemble import NetSpec
from mapf.learn.presets import get_preset
from mapf.learn.runner import net_spec


def test_tail_average_is_the_mean_of_each_version_once() -> None:
    avg = TailAverage()
    assert avg.add(torch.tensor([1.0, 2.0]), version=3)
    assert not avg.add(torch.tensor([100.0, 100.0]), version=3)  # the same round again
    assert not avg.add(torch.tensor([100.0, 100.0]), version=2)  # an older one
    assert avg.add(torch.tensor([3.0, 6.0]), version=5)
    assert torch.allclose(avg.mean(), torch.tensor([2.0, 4.0]))
    assert avg.count == 2 and avg.last_version == 5
    with pytest.raises(ValueError, match="shape"):
        avg.add(torch.zeros(3), version=6)
    with pytest.raises(ValueError, match="nothing"):
        TailAverage().mean()


def test_run_fraction_takes_the_further_of_episodes_and_time() -> None:
    assert run_fraction(0.0, None, 50, 200) == 0.25
    assert run_fraction(900.0, 30.0, 50, 200) == 0.5  # half of 30 minutes
    assert run_fraction(60.0, 30.0, 150, 200) == 0.75


def test_run_average_starts_at_its_fraction_and_resumes(tmp_path: Path) -> None:
    cfg = get_preset("tiny")
    assert cfg.target_average_from == 0.5
    spec = net_spec(cfg)
    one, two = torch.ones(spec_size(spec)), 3 * torch.ones(spec_size(spec))
    average = RunAverage(cfg, tmp_path, spec, resume=False)
    average.offer(one * 50, version=1, fraction=0.2)  # before half the run: not taken
    assert average.rounds == 0 and not (tmp_path / AVERAGE).exists()
    fallback = torch.zeros(spec_size(spec))
    assert average.network(fallback) is fallback  # nothing averaged: evaluate θ⁻
    average.offer(one, version=2, fraction=0.5)
    average.save(env_steps=10)
    resumed = RunAverage(cfg, tmp_path, spec, resume=True)  # continues the same mean
    assert resumed.rounds == 1
    resumed.offer(two, version=3, fraction=0.9)
    assert torch.allclose(resumed.network(fallback), 2 * torch.ones(spec_size(spec)))
    fresh = RunAverage(cfg, tmp_path, spec, resume=False)  # a new run in the same directory
    assert fresh.rounds == 0 and not (tmp_path / AVERAGE).exists()  # eval won't load it
    resumed.offer(one, version=1, fraction=1.0)  # versions start again: another team
    assert resumed.rounds == 1 and torch.allclose(resumed.network(fallback), one)
    off = RunAverage(cfg.model_copy(update={"target_average_from": None}), tmp_path, spec,
                     resume=True)
    off.offer(two, version=4, fraction=1.0)
    assert off.rounds == 0


def spec_size(spec: NetSpec) -> int:
    return spec.n_params


def test_evaluation_loads_the_average_when_the_run_has_one(tmp_path: Path) -> None:
    spec = net_spec(get_preset("tiny"))
    n = spec_size(spec)
    write_network(tmp_path / TARGET, torch.zeros(n), spec, version=7)
    assert default_network(tmp_path) == tmp_path / TARGET  # an older run: θ⁻
    write_network(tmp_path / AVERAGE, torch.ones(n), spec, rounds=4, version=7)
    assert default_network(tmp_path) == tmp_path / AVERAGE
    flat, loaded_spec, meta = load_target(tmp_path)
    assert float(flat.sum()) == n and loaded_spec == spec and meta["rounds"] == 4
    flat, _, _ = load_target(tmp_path, tmp_path / TARGET)  # --target picks θ⁻ explicitly
    assert float(flat.sum()) == 0.0
