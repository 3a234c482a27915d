"""Evaluation protocol: completion curves, steps to 85 % / 100 %, summaries with nulls."""

from __future__ import annotations

import numpy as np
import torch

from mapf.learn.ensemble import NetSpec, init_flat
from mapf.learn.evaluate import EpisodeResult, LearnedPolicy, mean_curve, run_episode, summarize
from mapf.world.baselines import OraclePolicy
from mapf.world.grid import GridWorld, WorldConfig


def _result(curve: list[float]) -> EpisodeResult:
    from mapf.learn.evaluate import _first_reach

    return EpisodeResult(curve[-1], curve, _first_reach(curve, 0.85), _first_reach(curve, 1.0),
                         0, 0.0, 4, 4)


def test_steps_to_levels_and_nulls() -> None:
    a = _result([0.25, 0.5, 0.9, 1.0])
    b = _result([0.25, 0.5, 0.5, 0.75])
    assert (a.steps_to_85, a.steps_to_100) == (3, 4)
    assert (b.steps_to_85, b.steps_to_100) == (None, None)
    s = summarize([a, b])
    assert s["completion"] == (1.0 + 0.75) / 2
    assert s["success"] == 0.5
    assert s["steps_to_85"] == 3 and s["steps_to_100"] == 4
    assert summarize([b])["steps_to_85"] is None


def test_mean_curve_holds_final_value() -> None:
    a, b = _result([0.5, 1.0]), _result([0.0, 0.25, 0.5, 0.75])
    assert mean_curve([a, b], 4) == [0.25, 0.625, 0.75, 0.875]


def test_run_episode_with_oracle_reaches_full_completion() -> None:
    goals = np.zeros((12, 12), dtype=bool)
    goals[2, 2:9] = True
    world = GridWorld(WorldConfig(k=2, max_steps=60), seed=0)
    r = run_episode(world, goals, OraclePolicy(), steps=60)
    assert r.completion == 1.0 and r.steps_to_100 == len(r.curve)
    assert r.n_agents == r.n_goals == 7


def test_learned_policy_acts_from_flat_params() -> None:
    world = GridWorld(WorldConfig(k=1, max_steps=5), seed=0)
    obs = world.reset(np.eye(6, dtype=bool))
    spec = NetSpec(world.obs_dim, 5, (8,))
    flat = init_flat(spec, seed=0)
    policy = LearnedPolicy(flat, spec)
    a = policy.act(world, obs)
    assert a.shape == (6,) and a.dtype == np.int64
    # A network whose last bias favours action 3 by far acts 3 everywhere.
    biased = flat.clone()
    biased[-5:] = torch.tensor([0.0, 0.0, 0.0, 1e6, 0.0])
    assert set(LearnedPolicy(biased, spec).act(world, obs).tolist()) == {3}
