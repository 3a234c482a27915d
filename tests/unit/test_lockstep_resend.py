"""The lockstep's retry rules: when the env resends an obs, and what an agent counts as a repeat."""

from __future__ import annotations

import numpy as np
import pytest

from mapf.wire.messages import ObsMsg
from services.agent_worker.acting import Decision, EnvState, hold
from services.env_worker.exchange import ResendTimer


def test_the_first_resend_waits_the_floor_or_four_typical_answers() -> None:
    timer = ResendTimer(0.2)
    assert timer.first_s() == 0.2  # nothing measured yet
    for _ in range(200):
        timer.took(0.01)  # fast answers: the floor stands
    assert timer.first_s() == 0.2
    for _ in range(200):
        timer.took(0.5)  # a big team's slow update: wait longer before resending
    assert timer.first_s() == pytest.approx(2.0, rel=0.01)


def obs(epoch: int, episode: int, step: int) -> ObsMsg:
    n = 2
    return ObsMsg(
        producer="env", epoch=epoch, seq=0, run="r", env="e", episode=episode, step=step,
        global_step=step, epsilon=0.0, body_ids=np.arange(n), slots=np.zeros(n, np.int64),
        obs=np.zeros((n, 1), np.uint8), spatial_shape=(1, 1, 1, 8),
        features=np.zeros((n, 9), np.float32), rewards=np.zeros(n, np.float32),
        dones=np.zeros(n, bool), episode_done=False,
    )


def test_a_repeat_is_the_same_env_process_episode_and_step() -> None:
    state = EnvState()
    first = obs(7, 3, 4)
    assert not state.repeats(first)  # nothing acted on yet
    none = np.zeros(0, np.int64)
    hold(state, first, Decision(none, np.zeros((0, 1), np.uint8), np.zeros((0, 9)), none))
    assert state.repeats(obs(7, 3, 4))
    assert not state.repeats(obs(7, 3, 5))  # the next step
    assert not state.repeats(obs(7, 4, 4))  # another episode
    assert not state.repeats(obs(8, 3, 4))  # a restarted env counting from scratch
