"""Per env: act for an ObsMsg's bodies, complete last step's transitions, hold this step's."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mapf.learn.acting import PendingTransitions, isin_ids
from mapf.learn.inputs import unpack_spatial
from mapf.learn.replay import PackedBatch, TransitionBatch
from mapf.learn.team import SlotTeam
from mapf.wire.messages import ObsMsg, PackedArrays


@dataclass
class EnvState:
    """What this worker holds for one env: the (s, a) of its bodies at (episode, step)."""

    episode: int = -1
    step: int = -1
    epoch: int = -1  # the env process's (a restarted env counts its episodes from 0 again)
    pending: PendingTransitions = field(default_factory=PendingTransitions)
    unsent: list[PackedArrays] = field(default_factory=list)  # finished, not yet pushed
    unsent_from: ObsMsg | None = None  # the newest message `unsent` holds transitions of

    def repeats(self, msg: ObsMsg) -> bool:
        """`msg` is the step this worker already acted on: the env sent it again."""
        return (msg.epoch, msg.episode, msg.step) == (self.epoch, self.episode, self.step)


def take_unsent(state: EnvState) -> PackedArrays | None:
    """The finished transitions held for the replay as one batch, in order; emptied."""
    batches, state.unsent = state.unsent, []
    if len(batches) <= 1:
        return batches[0] if batches else None
    return PackedArrays.of(PackedBatch.concat([b.packed() for b in batches]))


def _by_body(rows: np.ndarray, body_ids: np.ndarray, size: int) -> np.ndarray:
    """`rows` (one per listed body) scattered into an array indexed by body id."""
    out = np.zeros((size, *rows.shape[1:]), dtype=rows.dtype)
    out[body_ids] = rows
    return out


def complete(state: EnvState, msg: ObsMsg) -> tuple[PackedArrays | None, int]:
    """(the finished transitions, how many held ones had to be discarded).

    Held (s, a) complete only with the very next step of the same episode, and only if the
    message lists every held body: after a lost message, s′ would belong to another step.
    """
    held = state.pending.bodies
    if held.size == 0:
        return None, 0
    follows = msg.episode == state.episode and msg.step == state.step + 1
    if not follows or not isin_ids(held, msg.body_ids).all():
        state.pending.clear()
        return None, int(held.size)
    size = int(max(held.max(), msg.body_ids.max())) + 1
    # The pending rows hold s still bit-packed (the wire and replay form), so s′ is passed
    # packed too: PendingTransitions only indexes, it never looks inside the rows.
    batch: TransitionBatch | None = state.pending.complete(
        _by_body(msg.obs, msg.body_ids, size),
        _by_body(msg.features, msg.body_ids, size),
        _by_body(msg.rewards, msg.body_ids, size),
        _by_body(msg.dones, msg.body_ids, size),
    )
    if batch is None:
        return None, 0
    return PackedArrays.trusted(
        spatial=batch.spatial, features=batch.features, actions=batch.actions,
        rewards=batch.rewards, next_spatial=batch.next_spatial,
        next_features=batch.next_features, dones=batch.dones,
    ), 0


@dataclass
class Decision:
    """The actions for one ObsMsg's bodies that are still going, with the (s) they act from."""

    bodies: np.ndarray  # int64 body ids
    packed: np.ndarray  # their bit-packed s
    features: np.ndarray
    actions: np.ndarray  # int64


def act(msg: ObsMsg, team: SlotTeam, rng: np.random.Generator) -> Decision:
    """ε-greedy actions for the message's bodies that are not done (reads no env state)."""
    going = ~msg.dones
    bodies = msg.body_ids[going]
    if msg.episode_done or bodies.size == 0:
        none = np.zeros(0, dtype=np.int64)
        return Decision(bodies[:0], msg.obs[:0], msg.features[:0], none)
    packed, features = msg.obs[going], msg.features[going]
    spatial = unpack_spatial(packed, msg.spatial_shape)
    actions = team.act(msg.slots[going], spatial, features, msg.epsilon, rng)
    return Decision(bodies, packed, features, actions)


def hold(state: EnvState, msg: ObsMsg, decision: Decision) -> None:
    """Keep (s, a) for the next step to complete; call after `complete` for the same msg."""
    state.episode, state.step, state.epoch = msg.episode, msg.step, msg.epoch
    if decision.bodies.size == 0:
        state.pending.clear()
    else:
        state.pending.hold(decision.bodies, decision.packed, decision.features, decision.actions)
