"""`mapf chaos`'s seeded fault schedule: when, what kind, which target; decided before the run."""

from __future__ import annotations

import random
from dataclasses import dataclass

from mapf.wire.keys import AGENT_WORKER, REPLAY

ROUTER = "router"
KINDS = (AGENT_WORKER, REPLAY, ROUTER)


@dataclass(frozen=True)
class PlannedFault:
    """One fault: `at_s` seconds after every service is up, SIGKILL `target` (a service id, or
    the router, which is then started again on its port)."""

    n: int  # 1, 2, … in time order
    at_s: float
    kind: str  # agent_worker | replay | router
    target: str


def make_schedule(
    seed: int, faults: int, minutes: float, agent_workers: int, margin_s: float = 60.0,
    gap_s: float = 20.0,
) -> list[PlannedFault]:
    """`faults` faults over the run, none in its first or last `margin_s`, at least `gap_s`
    apart (a restarted service is back before the next one); every kind at least once when
    there are enough faults, the rest drawn at random. The same seed, the same schedule."""
    if faults < 1:
        raise ValueError(f"--faults must be at least 1, got {faults}")
    if agent_workers < 1:
        raise ValueError(f"--agent-workers must be at least 1, got {agent_workers}")
    if margin_s < 0 or gap_s < 0:
        raise ValueError(f"--margin-s and --gap-s must be 0 or more, got {margin_s}, {gap_s}")
    span = minutes * 60 - 2 * margin_s
    spare = span - (faults - 1) * gap_s
    if span < 0 or spare < 0:
        raise ValueError(
            f"--faults {faults} at least {gap_s:g}s apart (--gap-s) do not fit into --minutes "
            f"{minutes:g} without its first and last {margin_s:g}s (--margin-s): give more "
            f"minutes, fewer faults or smaller gaps")
    rng = random.Random(seed)
    # Uniform points in the spare time, sorted, each pushed on by the gaps before it: every
    # spacing ≥ gap_s and every time within [margin, end - margin].
    offsets = sorted(rng.uniform(0.0, spare) for _ in range(faults))
    times = [margin_s + t + i * gap_s for i, t in enumerate(offsets)]
    kinds = rng.sample(KINDS, min(faults, len(KINDS)))
    kinds += [rng.choice(KINDS) for _ in range(faults - len(kinds))]
    rng.shuffle(kinds)
    return [PlannedFault(i + 1, at, kind, target_of(kind, rng, agent_workers))
            for i, (at, kind) in enumerate(zip(times, kinds, strict=True))]


def target_of(kind: str, rng: random.Random, agent_workers: int) -> str:
    """The service id `mapf up` gives the target (up_plan: agent_worker-<i>, replay)."""
    if kind == AGENT_WORKER:
        return f"{AGENT_WORKER}-{rng.randrange(agent_workers)}"
    return kind
