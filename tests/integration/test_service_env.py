"""env_worker as a real process, with the test acting as its agent workers."""

from __future__ import annotations

import json
import signal
import time
from collections import defaultdict
from collections.abc import Callable

import numpy as np
import zenoh

from mapf.learn.presets import get_preset
from mapf.learn.schedule import linear_epsilon
from mapf.wire.keys import ENV_WORKER, Keys
from mapf.wire.messages import ObsMsg
from tests.integration.fakes import FakeAgent, random_policy
from tests.integration.services_helpers import Monitor, Services, wait_until

Open = Callable[[], zenoh.Session]
SHORT = json.dumps({"max_steps": 12})


def by_episode(obs: list[ObsMsg]) -> dict[int, list[ObsMsg]]:
    """Each episode's messages, a resent step's copies after the first left out."""
    out: dict[int, list[ObsMsg]] = defaultdict(list)
    for m in obs:
        if not out[m.episode] or out[m.episode][-1].step != m.step:
            out[m.episode].append(m)
    return out


def polled(monitor: Monitor) -> bool:
    """Take in what the metrics topics brought (for use inside a wait_until condition)."""
    monitor.poll()
    return True


def check_episode(msgs: list[ObsMsg], slots: int) -> None:
    """One worker's view of one episode: lockstep, outcomes of the previous step, terminal."""
    msgs.sort(key=lambda m: m.step)
    assert [m.step for m in msgs] == list(range(len(msgs)))
    assert [m.global_step - msgs[0].global_step for m in msgs] == list(range(len(msgs)))
    first, last = msgs[0], msgs[-1]
    assert not first.rewards.any() and not first.dones.any()
    assert last.episode_done and not any(m.episode_done for m in msgs[:-1])
    for a, b in zip(msgs, msgs[1:], strict=False):
        # The next message lists exactly the bodies that acted: the ones not done before.
        assert np.array_equal(b.body_ids, a.body_ids[~a.dones])
        # LocalRunner's terminal flags: a body that commits (+10) is done on that step.
        assert np.isin(b.rewards, np.array([-0.05, 10.0], np.float32)).all()
        assert b.dones[b.rewards > 0].all()
    for m in msgs:
        assert m.slots.max() < slots and m.epsilon == msgs[0].epsilon


def test_episodes_with_the_test_as_agent_worker(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    agent = FakeAgent(open_client(), keys, "fa", slots=2, policy=random_policy())
    proc = services.start(
        "env_worker", "env1", preset_overrides=SHORT, action_deadline_s=2.0, max_episodes=3
    )
    assert services.stop(proc, sig=None, timeout_s=60) == 0  # MAPF_MAX_EPISODES: exits by itself
    monitor.wait_counter(ENV_WORKER, "env1", "episodes", 3)  # its final metrics
    cfg = get_preset("tiny")
    for i, (env, result) in enumerate(monitor.episodes[:3]):
        assert env == "env1" and result["episode"] == i + 1
        assert result["missing_actions"] == 0 and result["workers"] == 1
        assert 0.0 <= result["completion"] <= 1.0 and 1 <= result["steps"] <= 12
        eps = linear_epsilon(i, cfg.eps_start, cfg.eps_end, cfg.eps_decay_episodes)
        assert result["epsilon"] == eps
    counters = monitor.counters(ENV_WORKER, "env1")
    assert counters["episodes"] == 3 and counters["missing_actions"] == 0
    assert len(monitor.episodes) == 3
    agent.close()
    episodes = by_episode(agent.obs)
    for e in range(3):
        check_episode(episodes[e], slots=2)
        assert episodes[e][0].epsilon == monitor.episodes[e][1]["epsilon"]


def test_silent_and_dead_workers_never_stall_an_episode(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    talker = FakeAgent(open_client(), keys, "talker", slots=1, policy=random_policy())
    silent = FakeAgent(open_client(), keys, "silent", slots=1, policy=lambda m: None)
    proc = services.start("env_worker", "env1", preset_overrides=SHORT, action_deadline_s=0.3)
    wait_until(lambda: polled(monitor) and monitor.episodes, 60, "an episode")
    _, result = monitor.episodes[0]
    assert result["workers"] == 2 and result["missing_actions"] > 0
    silent.close()  # token gone: later steps do not even wait for the deadline
    talker_bodies = len(by_episode(talker.obs)[0][0].body_ids)
    n_before = len(monitor.episodes)
    wait_until(lambda: polled(monitor) and len(monitor.episodes) >= n_before + 2, 60, "more")
    later = monitor.episodes[-1][1]
    assert later["workers"] == 1 and later["missing_actions"] == 0 and talker_bodies >= 1
    assert services.stop(proc, signal.SIGINT) == 0  # Ctrl-C: the same clean stop
    talker.close()
    warned = [ln for ln in proc.output().splitlines() if "no actions from" in ln]
    assert len(warned) == 1 and "silent" in warned[0], warned  # the first miss, once


def test_a_lost_answer_costs_a_resend_not_the_deadline(
    services: Services, monitor: Monitor, open_client: Open, keys: Keys
) -> None:
    """Every step's first obs goes unanswered (as if it or its act were lost); the resent
    copy is answered twice (a duplicate): no action goes missing, nothing is rejected."""
    seen: set[tuple[int, int]] = set()
    rng = np.random.default_rng(0)

    def second_copy(m: ObsMsg) -> np.ndarray | None:
        if (m.episode, m.step) not in seen:
            seen.add((m.episode, m.step))
            return None
        return rng.integers(0, 5, int((~m.dones).sum()))

    agent = FakeAgent(open_client(), keys, "fa", slots=2, policy=second_copy, copies=2)
    t0 = time.monotonic()
    proc = services.start("env_worker", "env1", preset_overrides=SHORT, max_episodes=2,
                          action_deadline_s=60, resend_after_s=0.05)
    assert services.stop(proc, sig=None, timeout_s=60) == 0  # 60 s per step without resends
    elapsed = time.monotonic() - t0
    monitor.wait_counter(ENV_WORKER, "env1", "episodes", 2)
    c = monitor.counters(ENV_WORKER, "env1")
    agent.close()
    asked = [m for m in agent.obs if not m.episode_done and (~m.dones).any()]
    steps = len({(m.episode, m.step) for m in asked})
    assert c["missing_actions"] == 0 and steps >= 2 and c["env_steps"] >= steps
    # Every step needed a resend (one, unless a slow answer met the doubled wait), and each
    # reached the worker.
    assert c["obs_resent"] == len(asked) - steps >= steps
    first = {(m.episode, m.step): m for m in reversed(asked)}
    for m in asked:  # the resent copy is the first one restamped
        f = first[(m.episode, m.step)]
        assert m.seq >= f.seq and np.array_equal(m.obs, f.obs) and m.epsilon == f.epsilon
    # Each copy after the first was answered twice; all but one answer per step are counted,
    # none rejected (the last step's may come after the env is done).
    extra = 2 * c["obs_resent"] - steps
    assert steps - 1 <= c["duplicate_acts"] + c["stale_acts"] <= extra
    assert not {k: v for k, v in c.items() if k.startswith("rejected") and v}
    assert elapsed < 30, elapsed
